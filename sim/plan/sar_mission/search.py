"""The finite search over the number of sweeps N (Proposition 1, eq. 42) for one scheme of seed 002."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from sim.plan.sar_mission.model import SarSolution
from sim.plan.sar_mission.params import SarParams
from sim.plan.sar_mission.sca import solve_sca

log = logging.getLogger(__name__)


@dataclass
class SearchResult:
    """Coverage per N of one scheme and the chosen N* (the least N reaching the largest coverage)."""

    mode: str
    n_bound: int  # eq. 42
    coverage_by_n: dict[int, float] = field(default_factory=dict)  # m^2; 0 where N is infeasible
    best: SarSolution | None = None

    @property
    def N_star(self) -> int:
        """Least N with the largest coverage (0 if none is feasible)."""
        return self.best.N if self.best is not None else 0


def search_n(bs: np.ndarray, p: SarParams, mode: str = "proposed", n_max: int | None = None,
             patience: int | None = 3, rel_tol: float = 1e-3) -> SearchResult:
    """Solve (P.1~) by Algorithm 1 for N = 1..min(eq. 42 bound, n_max); stop at the first infeasible N, or after
    `patience` successive N without a gain of rel_tol over the best (None: search every N)."""
    bound = p.n_bound()
    last = bound if n_max is None else min(bound, n_max)
    res = SearchResult(mode, bound)
    best_c, since_best = 0.0, 0
    for N in range(1, last + 1):
        z_init = None
        if res.best is not None:  # warm start: the best trajectory so far, resampled to N sweeps, same extent
            zb = res.best.z[:: p.M]
            z_init = np.interp(np.linspace(0.0, 1.0, N), np.linspace(0.0, 1.0, len(zb)), zb) * len(zb) / N
        sol = solve_sca(N, bs, p, mode, z_init=z_init)
        if sol is None:  # start z = z_min infeasible: more sweeps only move further out (README)
            res.coverage_by_n[N] = 0.0
            log.info("%s: N=%d infeasible, search stops", mode, N)
            break
        c = sol.coverage_m2(p)
        res.coverage_by_n[N] = c
        log.debug("%s: N=%d coverage %.1f m^2 (%d SCA iterations)", mode, N, c, len(sol.coverage_history) - 1)
        if c > best_c * (1.0 + rel_tol):
            best_c, res.best, since_best = c, sol, 0
        else:
            since_best += 1
            if patience is not None and since_best >= patience:
                break
    return res
