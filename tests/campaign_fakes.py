"""Cheap stand-ins for `run_case` (importable by Dask workers): instant metrics, a failure, a worker death."""

from __future__ import annotations

import os
import signal
import time
from typing import Any


def fake_case(scenario_path: str, overrides: dict[str, Any], out_dir: str, keep_files: bool) -> dict[str, Any]:
    """Metrics from the overrides in 0.2 s: Pd falls with wind (4 targets), PSCR 20 - wind dB."""
    time.sleep(0.2)
    wind = float(overrides.get("wind.mean_speed", 0.0))
    if wind == 13.0:
        raise RuntimeError("simulated failure at 13 m/s")
    if wind == 14.0:
        os.kill(os.getpid(), signal.SIGKILL)  # the worker dies mid-case
    detected = max(0, 4 - int(wind // 3))
    return {"metrics": {"pd": detected / 4, "pscr_mean_db": 20.0 - wind, "flight_time_s": 100.0 + wind},
            "timing_s": {"fly": 0.1, "total": 0.2}, "targets": 4, "targets_detected": detected,
            "peak_rss_mb": 100.0}


def slow_fake_case(scenario_path: str, overrides: dict[str, Any], out_dir: str, keep_files: bool) -> dict[str, Any]:
    """`fake_case` taking 1.5 s, so that an interrupt lands mid-campaign."""
    time.sleep(1.3)
    return fake_case(scenario_path, overrides, out_dir, keep_files)
