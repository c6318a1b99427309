"""The proposed scheme and the three benchmark schemes of seed 002 Sec. IV-A, each with its own N search."""

from __future__ import annotations

import numpy as np

from sim.plan.sar_mission.params import SarParams
from sim.plan.sar_mission.search import SearchResult, search_n

BENCHMARKS = ("fixed_altitude", "fixed_comm_power", "fixed_radar_power")  # benchmark schemes 1, 2, 3


def run_schemes(bs: np.ndarray, p: SarParams, n_max: int | None = None,
                patience: int | None = 3) -> dict[str, SearchResult]:
    """N search of the proposed scheme and of each benchmark for one BS position."""
    return {mode: search_n(bs, p, mode, n_max=n_max, patience=patience) for mode in ("proposed",) + BENCHMARKS}
