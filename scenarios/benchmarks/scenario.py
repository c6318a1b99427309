"""Benchmarks of the whole product: `run_scenario` on landmines end to end, `process_scenario_dataset` alone.

The scenario's own settings throughout (scenarios/landmines.toml and the schema's defaults), as `make scenario
NAME=landmines` and `make process` run them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gprsar.stage_timing import StageTiming, peak_rss_mb

RUN_DIR = Path("runs/bench/landmines")


def _landmines():
    from scenarios.overrides import find_scenario
    from scenarios.schema import load_scenario

    return load_scenario(find_scenario("landmines"))


def bench_scenario_landmines() -> dict[str, Any]:
    """`make scenario NAME=landmines` end to end (venv present): seconds, per-stage breakdown, peak MB."""
    from scenarios.runner import run_scenario

    s = _landmines()
    timing = StageTiming()
    with timing.stage("run_scenario"):
        report = run_scenario(s, RUN_DIR, show=False)
    sec = timing.seconds["run_scenario"]
    stages = {k: round(v, 2) for k, v in report["timing_s"].items()}
    return {"seconds": sec, "params": {"scenario": "landmines", "scheme": report["scheme"],
                                       "a_scans": report["radar"]["a_scans"]},
            "stages_s": stages,
            "note": "stages: " + ", ".join(f"{k} {v:.1f}s" for k, v in stages.items() if k != "total")}


def bench_chain_landmines_array() -> dict[str, Any]:
    """The processing chain (12 channels, forward/backward, co-registration, CFAR, scoring) on the landmines data."""
    from scenarios.runner import process_scenario_dataset, run_scenario

    s = _landmines()
    dataset = RUN_DIR / "dataset.h5"
    if not dataset.is_file():
        run_scenario(s, RUN_DIR, show=False)
    timing = StageTiming()
    with timing.stage("process"):
        summary = process_scenario_dataset(s, dataset, RUN_DIR / "chain_only")
    sec = timing.seconds["process"]
    stages = summary.get("timings_s", {})
    top = sorted(stages.items(), key=lambda kv: -kv[1])[:4]
    return {"seconds": sec, "params": {"dataset": str(dataset), "counts": summary.get("counts", {})},
            "stages_s": stages, "note": "largest stages: " + ", ".join(f"{k} {v:.2f}s" for k, v in top),
            "peak_mb_self": peak_rss_mb()}
