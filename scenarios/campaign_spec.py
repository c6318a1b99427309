"""Campaign files (scenarios/campaigns/*.toml): a base scenario, the parameters to vary and the metrics to keep.

A campaign is a set of cases, each one the base scenario with a few overrides (the same key paths as
`KEY=VALUE` overrides: `wind.mean_speed`, `flight.scheme`, `soil.layers[0].water_content`, `seed`, ...):

- every `[[grid]]` entry gives a path and its `values`; the grid is their Cartesian product;
- every `[[random]]` entry gives a path and a distribution (`uniform` low..high, `integers` low..high inclusive,
  `choice` of `values`); `draws` seeded draws (seed `seed`) are made and each is combined with every grid point.

`load_campaign` validates the file like a scenario file: every problem at once in one ConfigError, including the
problems of every case's resolved scenario (an override out of range names the campaign entry it came from).
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gprsar.config.validator import (ConfigError, Field, Problem, Report, Table, TableArray, check_table, describe,
                                     read_toml, valid)
from scenarios.model import Scenario
from scenarios.overrides import SCENARIO_DIR, ScenarioNotFoundError, find_scenario, key_path
from scenarios.schema import load_scenario, scenario_to_dict

CAMPAIGN_DIR = SCENARIO_DIR / "campaigns"

# what a case's report can give (name -> meaning); `targets` and `targets_detected` are always kept (Pd's CI)
METRICS: dict[str, str] = {
    "pd": "probability of detection: matched targets / targets",
    "pscr_mean_db": "mean PSCR over the targets [dB] (psm, else masked-sar)",
    "pscr_min_db": "lowest PSCR of the targets [dB]",
    "false_alarms": "detections matching no target [count]",
    "false_alarms_per_m2": "false alarms per square metre of the area [1/m2]",
    "detections": "detections of the CFAR [count]",
    "flight_time_s": "flown duration of the survey [s]",
    "coverage_pct": "cells with at least one sample [%]",
    "height_agl_std_m": "standard deviation of the array's height above ground [m]",
    "cross_track_rms_m": "RMS cross-track error of the flown path [m]",
    "samples_per_cell_mean": "mean samples per cell [count]",
}

DISTRIBUTIONS = ("uniform", "integers", "choice")

GRID = Table("grid", (
    Field("path", "str", "override key path (or short name such as WIND) to vary"),
), doc="One grid axis: `path` and `values = [...]` (numbers or strings); the grid is the product of the axes.",
    extra_ok=("values",))

RANDOM = Table("random", (
    Field("path", "str", "override key path (or short name) to draw"),
    Field("distribution", "str", "uniform: a float in [low, high); integers: an int in [low, high]; choice: one "
          "of `values`", choices=DISTRIBUTIONS),
    Field("low", "float", "lower bound (uniform, integers)", default=None),
    Field("high", "float", "upper bound (uniform, integers)", default=None),
), doc="One seeded random parameter; `draws` draws are made and each is combined with every grid point.",
    extra_ok=("values",))

CAMPAIGN = Table("", (
    Field("name", "str", "campaign name: results go to runs/campaigns/<name>/", default=None,
          default_doc="the file name without .toml", pattern=r"[A-Za-z0-9][A-Za-z0-9._-]*",
          pattern_doc="letters, digits, '.', '_' or '-'"),
    Field("description", "str", "one line on what the campaign decides", default=""),
    Field("scenario", "str", "base scenario: a library name (landmines, regress-small) or a path relative to the "
          "campaign file"),
    Field("seed", "int", "seed of the random draws", default=0, ge=0),
    Field("draws", "int", "random draws per grid point (needs [[random]] entries)", default=1, ge=1, le=100000),
    Field("pd_required", "float", "the Pd a go/no-go wind limit is stated at", default=0.8, gt=0.0, le=1.0),
    Field("keep_files", "bool", "keep each case's dataset.h5 and image.h5 and draw its figures and recording.rrd "
          "(else only report.json / report.md: faster)", default=False),
    TableArray("grid", GRID),
    TableArray("random", RANDOM),
), extra_ok=("metrics",))


@dataclass(frozen=True)
class Case:
    """One case: its position in the campaign, its overrides and the key (hash of the resolved scenario)."""

    index: int
    overrides: dict[str, Any]
    key: str

    def label(self) -> str:
        """Short readable text of the overrides, e.g. 'wind.mean_speed=6 flight.scheme=U-20'."""
        return " ".join(f"{k}={v}" for k, v in self.overrides.items())


@dataclass(frozen=True)
class Campaign:
    """A validated campaign file with its cases resolved."""

    name: str
    description: str
    scenario_path: Path
    seed: int
    draws: int
    pd_required: float
    keep_files: bool
    metrics: tuple[str, ...]
    varied: tuple[str, ...]  # key paths that vary, in file order
    cases: tuple[Case, ...] = field(default_factory=tuple)
    source_path: Path | None = None


def case_key(s: Scenario) -> str:
    """Hash (16 hex digits) of a resolved scenario: every key explicit, the source path left out."""
    text = json.dumps(scenario_to_dict(s), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def load_campaign(path: str | Path) -> Campaign:
    """Read and validate a campaign file and resolve its cases; ConfigError lists every problem at once."""
    path = Path(path)
    raw, text = read_toml(path)
    report = Report(str(path), text)
    c = check_table(CAMPAIGN, raw, "", report)
    metrics = _check_metrics(raw, report)
    base = _base_scenario(c, path, report)
    axes = [(_norm_path(g["path"]), _check_values(raw["grid"][i], f"grid[{i}]", report))
            for i, g in enumerate(c["grid"])]
    randoms = [_check_random(r, raw["random"][i], f"random[{i}]", report) for i, r in enumerate(c["random"])]
    paths = [p for p, _ in axes] + [r["path"] for r in randoms]
    where = [f"grid[{i}]" for i in range(len(axes))] + [f"random[{i}]" for i in range(len(randoms))]
    for n, p in enumerate(paths):
        if valid(p) and p in paths[:n]:
            report.add(f"{where[n]}.path", "each path varied once", f"'{p}' again")
    if c["draws"] is not None and valid(c["draws"]) and c["draws"] > 1 and not randoms:
        report.add("draws", "draws = 1 without [[random]] entries", describe(c["draws"]))
    cases: list[Case] = []
    if not report.problems and base is not None:
        cases = _resolve_cases(base, path, axes, randoms, c["seed"], c["draws"], where, report)
    report.raise_if_any()
    return Campaign(name=c["name"] or path.stem, description=c["description"], scenario_path=base,
                    seed=c["seed"], draws=c["draws"], pd_required=c["pd_required"], keep_files=c["keep_files"],
                    metrics=metrics, varied=tuple(paths), cases=tuple(cases), source_path=path)


def find_campaign(name: str | Path) -> Path:
    """A campaign file path, or a library campaign name ('smoke' -> scenarios/campaigns/smoke.toml)."""
    p = Path(name)
    if p.is_file():
        return p
    lib = CAMPAIGN_DIR / f"{p.stem}.toml"
    if p.suffix in ("", ".toml") and len(p.parts) == 1 and lib.is_file():
        return lib
    names = sorted(q.stem for q in CAMPAIGN_DIR.glob("*.toml"))
    raise FileNotFoundError(2, f"no campaign file (library campaigns: {', '.join(names)})", str(name))


def _norm_path(p: Any) -> Any:
    return key_path(p) if valid(p) and isinstance(p, str) else p


def _check_metrics(raw: dict[str, Any], report: Report) -> tuple[str, ...]:
    value = raw.get("metrics", list(METRICS))
    if not isinstance(value, list) or not all(isinstance(m, str) for m in value) or not value:
        report.add("metrics", f"a non-empty array of metric names ({', '.join(METRICS)})", describe(value))
        return tuple(METRICS)
    for i, m in enumerate(value):
        if m not in METRICS:
            guess = difflib.get_close_matches(m, list(METRICS), n=1, cutoff=0.5)
            report.add(f"metrics[{i}]", f"one of {', '.join(METRICS)}", f"the string '{m}'",
                       f"did you mean '{guess[0]}'?" if guess else "")
    return tuple(m for m in value if m in METRICS)


def _base_scenario(c: dict[str, Any], path: Path, report: Report) -> Path | None:
    name = c["scenario"]
    if not valid(name):
        return None
    rel = path.parent / name
    if rel.is_file():
        return rel
    try:
        return find_scenario(name)
    except ScenarioNotFoundError as exc:
        report.add("scenario", "a library scenario name or a scenario file path", f"'{name}'", str(exc))
        return None


def _scalar_list(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, (int, float, str, bool)) for v in value)


def _check_values(raw_item: dict[str, Any], where: str, report: Report) -> list[Any]:
    value = raw_item.get("values")
    if not _scalar_list(value):
        report.add(f"{where}.values", "a non-empty array of numbers or strings", describe(value)
                   if value is not None else "nothing (the key is required)")
        return []
    return list(value)


def _check_random(r: dict[str, Any], raw_item: dict[str, Any], where: str, report: Report) -> dict[str, Any]:
    out = dict(r, path=_norm_path(r["path"]))
    dist = r["distribution"]
    if dist == "choice":
        out["values"] = _check_values(raw_item, where, report)
    elif dist in ("uniform", "integers"):
        for k in ("low", "high"):
            if r[k] is None:
                report.add(f"{where}.{k}", f"a number ({dist} needs low and high)", "nothing")
        if valid(r["low"], r["high"]) and r["low"] is not None and r["high"] is not None and r["low"] > r["high"]:
            report.add(f"{where}.high", f"high >= low = {r['low']:g}", describe(r["high"]))
    return out


def _draws(randoms: list[dict[str, Any]], seed: int, draws: int) -> list[dict[str, Any]]:
    """`draws` dicts path -> drawn value, from one generator seeded with `seed` (same file, same draws)."""
    if not randoms:
        return [{}]
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(draws):
        d: dict[str, Any] = {}
        for r in randoms:
            if r["distribution"] == "uniform":
                d[r["path"]] = round(float(rng.uniform(r["low"], r["high"])), 6)
            elif r["distribution"] == "integers":
                d[r["path"]] = int(rng.integers(int(r["low"]), int(r["high"]), endpoint=True))
            else:
                d[r["path"]] = r["values"][int(rng.integers(len(r["values"])))]
        out.append(d)
    return out


def _resolve_cases(base: Path, path: Path, axes: list[tuple[str, list[Any]]], randoms: list[dict[str, Any]],
                   seed: int, draws: int, where: list[str], report: Report) -> list[Case]:
    """Every case's overrides and key; each case's scenario problems are reported against the campaign entry."""
    grid = [dict(zip([p for p, _ in axes], combo)) for combo in itertools.product(*[v for _, v in axes])]
    origin = {p: w for p, w in zip([p for p, _ in axes] + [r["path"] for r in randoms], where)}
    cases: list[Case] = []
    seen: set[str] = set()
    problems: dict[tuple[str, str, str, str], list[str]] = {}
    for point in grid:
        for drawn in _draws(randoms, seed, draws):
            overrides = {**point, **drawn}
            try:
                s = load_scenario(base, overrides)
            except ConfigError as exc:
                for p in exc.problems:
                    entry = next((w for k, w in origin.items() if p.path == k or p.path.startswith(k)), "scenario")
                    problems.setdefault((entry, p.path, p.expected, p.found), []).append(p.hint)
                continue
            key = case_key(s)
            if key in seen:
                continue  # two draws giving the same resolved scenario are one case
            seen.add(key)
            cases.append(Case(len(cases), overrides, key))
    for (entry, spath, expected, found), hints in sorted(problems.items()):
        hint = f"{base.name}: {spath} in {len(hints)} case(s), e.g. {hints[0]}".rstrip(", e.g. ")
        report.add(entry if entry == "scenario" else f"{entry}.values", expected, found, hint)
    return cases


def resolved_value(s: Scenario, path: str) -> Any:
    """The value at key path `path` ('soil.layers[0].water_content') of a resolved scenario, or None."""
    node: Any = scenario_to_dict(s)
    for part in path.split("."):
        m = re.fullmatch(r"([A-Za-z_][A-Za-z0-9_\-]*)((?:\[\d+\])*)", part)
        if m is None or not isinstance(node, dict) or m.group(1) not in node:
            return None
        node = node[m.group(1)]
        for i in (int(x) for x in re.findall(r"\d+", m.group(2))):
            if not isinstance(node, list) or i >= len(node):
                return None
            node = node[i]
    return node


__all__ = ["CAMPAIGN", "Campaign", "Case", "METRICS", "Problem", "case_key", "find_campaign", "load_campaign",
           "resolved_value"]
