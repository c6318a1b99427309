"""Benchmark of the flight twin: the landmines U-20 mission of seed 001 (4.5 m x 12 m, ~10 min of flight).

`python -m sim.flight.bench_flight` prints the result as JSON (the `flight_landmines_u20` entry of bench.json).
"""

from __future__ import annotations

import json
import resource
import sys
import time
from typing import Any

from gprsar.radar.array_presets import array_preset
from gprsar.scene import Terrain
from sim.flight.simulate import fly_survey
from sim.plan.survey_plan import SurveyPlan

AREA = (0.0, 4.5, 0.0, 12.0)  # seed 001 Sec. VI landmine scenario [m]


def landmines_u20_plan(margin_along: float = 1.0) -> SurveyPlan:
    """The U-20 plan over the landmine area at 1.5 m AGL and 0.5 m/s (sim.plan's planner)."""
    from sim.plan.sweep_patterns import plan_survey

    return plan_survey(AREA, "U-20", array_preset("array-3x4"), 1.5, 0.5, margin_along=margin_along)


def bench_flight(seed: int = 0, max_sweeps: int | None = None, heading: str = "fixed") -> dict[str, Any]:
    """Fly the U-20 landmines mission in the default (moderate gusty) wind and time it; max_sweeps trims it.

    heading "fixed" is the scenarios' default ([flight] heading); "nose-forward" turns 180 deg per reversal.
    """
    from sim.sense.imu import ImuConfig
    from sim.sense.rangefinder import RangefinderConfig
    from sim.sense.rtk import RtkConfig
    from sim.wind.wind_field import WindConfig

    plan = landmines_u20_plan()
    if max_sweeps is not None:
        if max_sweeps < 1:
            raise ValueError(f"max_sweeps must be >= 1, got {max_sweeps}")
        plan = SurveyPlan(plan.scheme, plan.area, plan.height_agl, plan.speed, plan.sweeps[:max_sweeps],
                          plan.turn_radius)
    geometry = array_preset("array-3x4")
    kw = dict(terrain=Terrain(), wind=WindConfig(), rtk=RtkConfig(), rangefinder=RangefinderConfig(),
              imu=ImuConfig(), geometry=geometry, heading=heading)
    warm = SurveyPlan(plan.scheme, plan.area, plan.height_agl, plan.speed, plan.sweeps[:1])
    fly_survey(warm, seed=seed, **kw)  # JIT caches and imports warm
    t0 = time.perf_counter()
    c0 = time.process_time()
    log = fly_survey(plan, seed=seed, **kw)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    from sim.flight.realism import flight_realism

    real = flight_realism(log)
    return {
        "name": "flight_landmines_u20",
        "seconds": wall,
        "sim_seconds": log.duration,
        "real_time_factor": log.duration / wall,
        "peak_mb": peak_mb,
        "params": {"scheme": plan.scheme, "sweeps": len(plan.sweeps), "area": list(plan.area),
                   "height_agl": plan.height_agl, "speed": plan.speed, "control_rate_hz": 100,
                   "physics_dt": 0.002, "integrator": "implicitfast", "seed": seed, "heading": heading},
        "note": (f"cpu {cpu:.1f} s (real-time factor on CPU time {log.duration / cpu:.0f}x); single thread; "
                 f"AGL std {real['height_agl_std'] * 100:.1f} cm, cross-track RMS "
                 f"{real['cross_track_rms'] * 100:.1f} cm in the default moderate wind"),
    }


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else None
    print(json.dumps(bench_flight(max_sweeps=n), indent=2))
