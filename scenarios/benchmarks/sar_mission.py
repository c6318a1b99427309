"""Speed of seed 002's N search (Table I case, BS at [-150, 25, 25] m): the proposed scheme's SCA per N."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from gprsar.stage_timing import peak_rss_mb
from sim.plan.sar_mission.params import SarParams
from sim.plan.sar_mission.search import search_n


def bench_sar_n_search(bs: tuple[float, float, float] = (-150.0, 25.0, 25.0)) -> dict[str, Any]:
    """Time the N search of the proposed scheme with the Table I parameters (wall s)."""
    p = SarParams.load()
    t0 = time.perf_counter()
    res = search_n(np.array(bs), p, "proposed")
    wall = time.perf_counter() - t0
    return {"name": "sar_mission_n_search", "seconds": wall, "peak_mb": peak_rss_mb(),
            "params": {"bs_m": list(bs), "n_bound_eq42": p.n_bound(), "n_searched": len(res.coverage_by_n)},
            "note": f"N* = {res.N_star}, coverage {res.best.coverage_m2(p):.0f} m^2 (seed 002, Table I as printed)"}
