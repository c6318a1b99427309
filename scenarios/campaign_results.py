"""The campaign's results table (one row per case, Parquet, rewritten atomically) and its statistics.

The table `runs/campaigns/<name>/results.parquet` is replaced whole (write to a temporary file, then rename)
after every finished case, so Ctrl-C, a killed worker or a killed client leaves the last consistent table.
Statistics: Wilson score interval for Pd (targets detected out of targets, pooled over cases), percentile
bootstrap for the mean of a metric, and the go/no-go wind limit per scheme at a stated Pd.
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

log = logging.getLogger(__name__)

RESULTS_FILE = "results.parquet"
STATUS_OK = "ok"
STATUS_FAILED = "failed"
WIND = "wind.mean_speed"
SCHEME = "flight.scheme"


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a results table (empty when the file does not exist)."""
    p = Path(path)
    if not p.is_file():
        return []
    return pq.read_table(p).to_pylist()


def write_rows(path: str | Path, rows: Sequence[dict[str, Any]]) -> None:
    """Write rows as a Parquet table atomically (temporary file + rename); columns are the union of the keys."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    columns: dict[str, None] = {}
    for r in rows:
        columns.update(dict.fromkeys(r))
    table = pa.Table.from_pylist([{c: _cell(r.get(c)) for c in columns} for r in rows])
    tmp = p.with_name(f".{p.name}.{os.getpid()}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, p)


def _cell(v: Any) -> Any:
    """One table cell: NaN becomes null (metrics are already floats, so columns keep one type)."""
    if isinstance(v, float) and math.isnan(v):
        return None
    return v


def merge_row(rows: list[dict[str, Any]], row: dict[str, Any]) -> list[dict[str, Any]]:
    """Rows with `row` in place of any earlier row of the same case key."""
    return [r for r in rows if r.get("case_key") != row.get("case_key")] + [row]


def completed_keys(rows: Iterable[dict[str, Any]]) -> set[str]:
    """Case keys of rows that finished with status ok (a rerun skips these; failed cases are run again)."""
    return {r["case_key"] for r in rows if r.get("status") == STATUS_OK}


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float, float]:
    """Estimate and Wilson score interval of a binomial proportion k/n; (nan, 0, 1) when n = 0."""
    if n <= 0:
        return math.nan, 0.0, 1.0
    from scipy.stats import norm

    z = float(norm.ppf(0.5 + confidence / 2.0))
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return p, max(0.0, centre - half), min(1.0, centre + half)


def bootstrap_mean(values: Sequence[float], confidence: float = 0.95, n_boot: int = 2000,
                   seed: int = 0) -> tuple[float, float, float]:
    """Mean and percentile-bootstrap interval of the mean (seeded); (nan, nan, nan) when no finite value."""
    x = np.asarray([v for v in values if v is not None and np.isfinite(v)], dtype=float)
    if x.size == 0:
        return math.nan, math.nan, math.nan
    if x.size == 1:
        return float(x[0]), float(x[0]), float(x[0])
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(n_boot, x.size))].mean(axis=1)
    a = (1.0 - confidence) / 2.0
    return float(x.mean()), float(np.quantile(means, a)), float(np.quantile(means, 1 - a))


def group_rows(rows: Iterable[dict[str, Any]], keys: Sequence[str]) -> dict[tuple[Any, ...], list[dict[str, Any]]]:
    """Ok rows grouped by the values of `keys` (sorted by group)."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in rows:
        if r.get("status") == STATUS_OK:
            groups.setdefault(tuple(r.get(k) for k in keys), []).append(r)
    return dict(sorted(groups.items(), key=lambda kv: tuple(str(v) if isinstance(v, str) else v for v in kv[0])))


def pd_by_wind(rows: Iterable[dict[str, Any]]) -> dict[str, list[dict[str, float]]]:
    """Per scheme, per mean wind [m/s]: pooled Pd with its Wilson 95 % interval and the case count."""
    out: dict[str, list[dict[str, float]]] = {}
    for (scheme, wind), rs in group_rows(rows, (SCHEME, WIND)).items():
        k = sum(int(r.get("targets_detected") or 0) for r in rs)
        n = sum(int(r.get("targets") or 0) for r in rs)
        p, lo, hi = wilson_interval(k, n)
        out.setdefault(str(scheme), []).append({"wind": float(wind), "pd": p, "lo": lo, "hi": hi, "k": k, "n": n,
                                                "cases": len(rs)})
    return out


def mean_by_wind(rows: Iterable[dict[str, Any]], metric: str) -> dict[str, list[dict[str, float]]]:
    """Per scheme, per mean wind [m/s]: mean of `metric` with its bootstrap 95 % interval."""
    out: dict[str, list[dict[str, float]]] = {}
    for (scheme, wind), rs in group_rows(rows, (SCHEME, WIND)).items():
        m, lo, hi = bootstrap_mean([r.get(metric) for r in rs])
        out.setdefault(str(scheme), []).append({"wind": float(wind), "mean": m, "lo": lo, "hi": hi,
                                                "cases": len(rs)})
    return out


def mean_by_scheme(rows: Iterable[dict[str, Any]], metric: str) -> dict[str, dict[str, float]]:
    """Per scheme: mean of `metric` over all its cases with the bootstrap 95 % interval."""
    out = {}
    for (scheme,), rs in group_rows(rows, (SCHEME,)).items():
        m, lo, hi = bootstrap_mean([r.get(metric) for r in rs])
        out[str(scheme)] = {"mean": m, "lo": lo, "hi": hi, "cases": len(rs)}
    return out


def wind_limits(rows: Iterable[dict[str, Any]], pd_required: float) -> dict[str, dict[str, float | None]]:
    """Go/no-go mean wind limit [m/s] per scheme: the highest tested wind up to which every tested wind keeps
    Pd >= pd_required, by the estimate (`estimate`) and by the Wilson lower bound (`conservative`); None when
    even the calmest tested wind fails."""
    out: dict[str, dict[str, float | None]] = {}
    for scheme, pts in pd_by_wind(rows).items():
        limits: dict[str, float | None] = {}
        for name, col in (("estimate", "pd"), ("conservative", "lo")):
            limit = None
            for pt in sorted(pts, key=lambda q: q["wind"]):
                if not pt[col] >= pd_required:
                    break
                limit = pt["wind"]
            limits[name] = limit
        limits["max_tested_wind"] = max(pt["wind"] for pt in pts)
        out[scheme] = limits
    return out


def summary(rows: Sequence[dict[str, Any]], pd_required: float) -> dict[str, Any]:
    """The campaign summary written beside the table: counts, Pd / PSCR per wind and scheme, wind limits."""
    ok = [r for r in rows if r.get("status") == STATUS_OK]
    walls = [float(r["wall_s"]) for r in ok if r.get("wall_s") is not None]
    return {
        "cases": len(rows), "ok": len(ok), "failed": len(rows) - len(ok),
        "case_wall_s_mean": float(np.mean(walls)) if walls else None,
        "pd_required": pd_required,
        "pd_by_wind": pd_by_wind(rows) if ok and WIND in ok[0] else {},
        "pscr_mean_db_by_wind": mean_by_wind(rows, "pscr_mean_db") if ok and WIND in ok[0] else {},
        "flight_time_s_by_scheme": mean_by_scheme(rows, "flight_time_s") if ok else {},
        "wind_limit_m_s": wind_limits(rows, pd_required) if ok and WIND in ok[0] else {},
        "confidence": 0.95,
        "intervals": "Pd: Wilson score over targets pooled per (scheme, wind); means: percentile bootstrap, "
                     "2000 resamples, seed 0",
    }
