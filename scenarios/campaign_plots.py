"""The campaign's figures with 95 % intervals: Pd and mean PSCR versus wind per scheme, flight time per scheme.

Pd carries the Wilson score interval (targets pooled per scheme and wind), means the percentile bootstrap; the Pd
figure marks the stated Pd and each scheme's go/no-go wind limit. Inputs are `campaign_results.summary` dicts.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

log = logging.getLogger(__name__)


def _errorbars(ax: Any, pts: list[dict[str, float]], ycol: str, label: str, color: Any, shift: float = 0.0) -> None:
    """Points with asymmetric error bars from columns lo / hi, shifted `shift` [m/s] so schemes do not overlap."""
    x = np.array([p["wind"] for p in pts]) + shift
    y = np.array([p[ycol] for p in pts], dtype=float)
    lo = np.array([p["lo"] for p in pts], dtype=float)
    hi = np.array([p["hi"] for p in pts], dtype=float)
    ax.errorbar(x, y, yerr=[np.nan_to_num(y - lo), np.nan_to_num(hi - y)], marker="o", capsize=4, label=label,
                color=color)


def plot_pd_vs_wind(summary: dict[str, Any], path: str | Path) -> Path:
    """PNG of Pd [-] versus mean wind [m/s] per scheme (Wilson 95 %), the stated Pd and the wind limits."""
    import matplotlib

    tab = matplotlib.colormaps["tab10"]
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.add_subplot()
    req = summary["pd_required"]
    n = len(summary["pd_by_wind"])
    for i, (scheme, pts) in enumerate(summary["pd_by_wind"].items()):
        _errorbars(ax, pts, "pd", scheme, tab(i % 10), 0.08 * (i - (n - 1) / 2))
        limit = summary["wind_limit_m_s"].get(scheme, {}).get("estimate")
        if limit is not None:
            ax.axvline(limit, color=tab(i % 10), ls=":", lw=1)
    ax.axhline(req, color="k", ls="--", lw=1, label=f"stated Pd {req:g}")
    ax.set(xlabel="mean wind speed [m/s]", ylabel="Pd", ylim=(-0.02, 1.02),
           title="Pd vs wind (95 % Wilson); dotted: go/no-go limit")
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_pscr_vs_wind(summary: dict[str, Any], path: str | Path) -> Path:
    """PNG of the mean PSCR [dB] over targets and cases versus mean wind [m/s] per scheme (bootstrap 95 %)."""
    import matplotlib

    tab = matplotlib.colormaps["tab10"]
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.add_subplot()
    n = len(summary["pscr_mean_db_by_wind"])
    for i, (scheme, pts) in enumerate(summary["pscr_mean_db_by_wind"].items()):
        pts = [p for p in pts if not math.isnan(p["mean"])]
        if pts:
            _errorbars(ax, pts, "mean", scheme, tab(i % 10), 0.08 * (i - (n - 1) / 2))
    ax.set(xlabel="mean wind speed [m/s]", ylabel="mean PSCR [dB]", title="PSCR vs wind (bootstrap 95 %)")
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_flight_time(summary: dict[str, Any], path: str | Path) -> Path:
    """PNG of bars of the mean flight time [s] per scheme (bootstrap 95 %)."""
    per = summary["flight_time_s_by_scheme"]
    names = list(per)
    m = np.array([per[n]["mean"] for n in names], dtype=float)
    lo = np.array([per[n]["lo"] for n in names], dtype=float)
    hi = np.array([per[n]["hi"] for n in names], dtype=float)
    fig = Figure(figsize=(max(3.5, 1.2 * len(names) + 2), 3.6), layout="constrained")
    ax = fig.add_subplot()
    ax.bar(names, m, yerr=[np.nan_to_num(m - lo), np.nan_to_num(hi - m)], capsize=5, color="tab:blue")
    ax.set(xlabel="scheme", ylabel="flight time [s]", title="flight time per scheme (bootstrap 95 %)")
    return _save(fig, path)


def write_plots(summary: dict[str, Any], out: str | Path) -> dict[str, Path]:
    """Every figure the summary has data for, into out/ (pd_vs_wind.png, pscr_vs_wind.png, flight_time.png)."""
    out = Path(out)
    figs: dict[str, Path] = {}
    if summary.get("pd_by_wind"):
        figs["pd_vs_wind"] = plot_pd_vs_wind(summary, out / "pd_vs_wind.png")
    if summary.get("pscr_mean_db_by_wind"):
        figs["pscr_vs_wind"] = plot_pscr_vs_wind(summary, out / "pscr_vs_wind.png")
    if summary.get("flight_time_s_by_scheme") and any(
            not math.isnan(v["mean"]) for v in summary["flight_time_s_by_scheme"].values()):
        figs["flight_time"] = plot_flight_time(summary, out / "flight_time.png")
    return figs


def _save(fig: Figure, path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=110)
    log.debug("wrote %s", p)
    return p
