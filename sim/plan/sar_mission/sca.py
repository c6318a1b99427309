"""Problem (P.2) of seed 002 (eq. 22-35) built in CasADi and solved by SCA (Algorithm 1) for a fixed N."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from sim.plan.sar_mission.model import SarSolution, constraint_violations, expand, x_from_z, y_positions
from sim.plan.sar_mission.params import SarParams

log = logging.getLogger(__name__)

MODES = ("proposed", "fixed_altitude", "fixed_comm_power", "fixed_radar_power")
FEAS_TOL = 1e-6  # largest relative violation of C1-C11 accepted for an SCA iterate


@dataclass(frozen=True)
class _Geometry:
    """Per-sweep constants of the link constraint for one N and one BS position."""

    dy2_max: np.ndarray  # worst (y(n) - y_b)^2 of each sweep (m^2)
    dy2_sum: np.ndarray  # sum of (y(n) - y_b)^2 over the sweep's slots in the energy sum (m^2)
    slots: np.ndarray  # number of the sweep's slots in the energy sum (eq. 39 sums n = 1..NM-1)


def _geometry(N: int, bs: np.ndarray, p: SarParams) -> _Geometry:
    """Worst-slot and summed azimuth offsets to the BS for each sweep."""
    dy2 = ((y_positions(N, p) - bs[1]) ** 2).reshape(N, p.M)
    counted = dy2.copy()
    counted[-1, -1] = 0.0
    slots = np.full(N, p.M, dtype=float)
    slots[-1] -= 1
    return _Geometry(dy2.max(axis=1), counted.sum(axis=1), slots)


def _f1_np(z: np.ndarray, p: SarParams) -> np.ndarray:
    """f_1(z) = A 2^(alpha z) - 1 of eq. 26 (dimensionless)."""
    return np.expm1(math.log(2.0) * (p.log2_A + p.alpha_per_m * z))


def _df1_np(z: np.ndarray, p: SarParams) -> np.ndarray:
    """Derivative of f_1 (1/m)."""
    return math.log(2.0) * p.alpha_per_m * 2.0 ** (p.log2_A + p.alpha_per_m * z)


class P2Solver:
    """(P.2) for one N, BS and scheme as a CasADi/IPOPT problem parameterised by the SCA point (z^(j), x^(j))."""

    def __init__(self, N: int, bs: np.ndarray, p: SarParams, mode: str = "proposed") -> None:
        if mode not in MODES:
            raise ValueError(f"unknown scheme {mode!r}; one of {MODES}")
        self.N, self.bs, self.p, self.mode = N, np.asarray(bs, float), p, mode
        self.geo = _geometry(N, self.bs, p)
        self._build()

    def _build(self) -> None:
        """Symbolic (P.2): variables z, P_sar, psi, t, u (per sweep) and P_c (fixed comm power scheme)."""
        N, p, bs, g = self.N, self.p, self.bs, self.geo
        t1, t2, ln2 = math.tan(p.theta1), math.tan(p.theta2), math.log(2.0)
        z, ps, psi, t, u = (ca.SX.sym(s, N) for s in ("z", "ps", "psi", "t", "u"))
        pc = ca.SX.sym("pc", 1)
        zj, xj, s1, s3 = (ca.SX.sym(s, N) for s in ("zj", "xj", "s1", "s3"))
        x = ca.SX.sym("x", N)  # C3, C4, C5 hold by one value per sweep; C1, C2 are linear equalities below
        c12 = ca.vertcat(x[0] + t1 * z[0], *[x[k] - x[k - 1] - t2 * z[k - 1] + t1 * z[k] for k in range(1, N)])
        f1 = ca.expm1(ln2 * (p.log2_A + p.alpha_per_m * z))
        f2 = (x - bs[0]) ** 2
        f4 = (z - bs[2]) ** 2
        f1j = ca.expm1(ln2 * (p.log2_A + p.alpha_per_m * zj))
        df1j = ln2 * p.alpha_per_m * 2.0 ** (p.log2_A + p.alpha_per_m * zj)
        lin_F1 = f1j**2 + 2.0 * f1j * df1j * (z - zj)  # eq. 27 / 30
        lin_F2 = (xj - bs[0]) ** 4 + 4.0 * (xj - bs[0]) ** 3 * (x - xj)  # eq. 28
        lin_F4 = (zj - bs[2]) ** 4 + 4.0 * (zj - bs[2]) ** 3 * (z - zj)  # eq. 31
        # upper bound of f1*(f2 + f4) by the (scaled) difference-of-convex split, eq. 26, 29, 32-33
        H = 0.5 * t**2 - 0.5 * (s1**2 * lin_F1 + lin_F2 / s1**2) + 0.5 * u**2 - 0.5 * (s3**2 * lin_F1 + lin_F4 / s3**2)
        gam = p.gamma
        worst = (H + f1 * g.dy2_max) / gam  # largest P_com the sweep needs (W)
        g_list = [psi / 1e4 - (z / 100.0) ** 2,  # C7a (eq. 22) as psi >= z^2
                  (ps * p.beta_w_inv_m3 / 1e6) * (z / 100.0) - (psi / 1e4) ** 2,  # C7b (eq. 23)
                  t - (s1 * f1 + f2 / s1),  # C8a (eq. 34)
                  u - (s3 * f1 + f4 / s3)]  # C8b (eq. 35)
        g_list.append(c12)
        lb = [np.zeros(N)] * 4 + [np.zeros(N)]
        ub = [np.full(N, np.inf)] * 4 + [np.zeros(N)]
        if self.mode == "fixed_comm_power":
            g_list.append(pc - worst)
            e_com = pc * (N * p.M - 1)
        else:
            g_list.append(p.P_com_max_w - worst)  # C8 with the least P_com(n) = LHS(n)/gamma, and C9
            e_com = ca.sum1(g.slots * H + f1 * g.dy2_sum) / gam
        lb.append(np.zeros(N))
        ub.append(np.full(N, np.inf))
        energy = p.delta_t_s * (ca.sum1(g.slots * (ps + p.P_prop_w)) + e_com)  # C10-C11 telescoped (eq. 40)
        g_list.append(ca.vertcat(1.0 - energy / p.q_start_j))
        lb.append(np.zeros(1))
        ub.append(np.full(1, np.inf))
        if self.mode == "fixed_altitude" and N > 1:
            g_list.append(z[1:] - z[0])
            lb.append(np.zeros(N - 1)); ub.append(np.zeros(N - 1))
        if self.mode == "fixed_radar_power" and N > 1:
            g_list.append(ps[1:] - ps[0])
            lb.append(np.zeros(N - 1)); ub.append(np.zeros(N - 1))
        w = ca.vertcat(z, ps, psi, t, u, pc, x)
        nlp = {"x": w, "p": ca.vertcat(zj, xj, s1, s3), "f": -ca.sum1(z) / (N * p.z_max_m),
               "g": ca.densify(ca.vertcat(*g_list))}
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-9,
                "ipopt.constr_viol_tol": 1e-10, "ipopt.max_iter": 500}
        self.solver = ca.nlpsol("p2", "ipopt", nlp, opts)
        self.lbg, self.ubg = np.concatenate(lb), np.concatenate(ub)
        inf = np.inf
        self.lbx = np.concatenate([np.full(N, p.z_min_m), np.zeros(4 * N), [0.0]])  # C6, C9
        self.ubx = np.concatenate([np.full(N, p.z_max_m), np.full(N, p.P_sar_max_w), np.full(3 * N, inf),
                                   [p.P_com_max_w if self.mode == "fixed_comm_power" else 0.0], np.full(N, inf)])
        self.lbx = np.concatenate([self.lbx, np.full(N, -inf)])

    def solve(self, z_j: np.ndarray, ps_j: np.ndarray, pc_j: float) -> np.ndarray | None:
        """One (P.2) solve around z_j; the new sweep altitudes, or None if IPOPT failed."""
        p, bs = self.p, self.bs
        x_j = x_from_z(z_j, p)
        f1 = _f1_np(z_j, p)
        f2 = (x_j - bs[0]) ** 2
        f4 = np.maximum((z_j - bs[2]) ** 2, 1e-6)
        s1, s3 = np.sqrt(f2 / f1), np.sqrt(f4 / f1)
        w0 = np.concatenate([z_j, ps_j, z_j**2, s1 * f1 + f2 / s1, s3 * f1 + f4 / s3, [pc_j], x_j])
        res = self.solver(x0=w0, p=np.concatenate([z_j, x_j, s1, s3]), lbx=self.lbx, ubx=self.ubx,
                          lbg=self.lbg, ubg=self.ubg)
        status = self.solver.stats()["return_status"]
        if status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
            log.debug("P.2 N=%d %s: IPOPT %s", self.N, self.mode, status)
            return None
        return np.clip(np.asarray(res["x"]).ravel()[: self.N], p.z_min_m, p.z_max_m)


def realise(z_sweeps: np.ndarray, bs: np.ndarray, p: SarParams, mode: str) -> SarSolution:
    """Per-slot mission for sweep altitudes z: the least radar and comm powers meeting C7 and C8 for the scheme."""
    ps = z_sweeps**3 / p.beta_w_inv_m3  # C7 with equality
    if mode == "fixed_radar_power":
        ps = np.full_like(ps, ps.max())
    sol = expand(z_sweeps, ps, None, bs, p)
    if mode == "fixed_comm_power":
        sol = expand(z_sweeps, ps, float(sol.P_com.max()), bs, p)
    return sol


def is_feasible(sol: SarSolution, bs: np.ndarray, p: SarParams, tol: float = FEAS_TOL) -> bool:
    """Whether a per-slot mission meets every original constraint C1-C11 within tol."""
    return max(constraint_violations(sol, bs, p).values()) <= tol


def solve_sca(N: int, bs: np.ndarray, p: SarParams, mode: str = "proposed", eps: float = 1e-6,
              max_iter: int = 50, z_init: np.ndarray | None = None) -> SarSolution | None:
    """Algorithm 1 for a fixed N from z_init if it is feasible, else from the lowest trajectory z = z_min;
    None if z = z_min is infeasible."""
    bs = np.asarray(bs, float)
    z = np.full(N, p.z_min_m)
    sol = realise(z, bs, p, mode)
    if not is_feasible(sol, bs, p):
        return None
    if z_init is not None:
        z_try = np.clip(np.asarray(z_init, float), p.z_min_m, p.z_max_m)
        if mode == "fixed_altitude":
            z_try = np.full(N, z_try.min())
        cand = realise(z_try, bs, p, mode)
        if is_feasible(cand, bs, p) and cand.coverage_m2(p) > sol.coverage_m2(p):
            z, sol = z_try, cand
    solver = P2Solver(N, bs, p, mode)
    history = [sol.coverage_m2(p)]
    for _ in range(max_iter):
        z_new = solver.solve(z, sol.P_sar[:: p.M].copy(), float(sol.P_com.max()))
        if z_new is None:
            break
        cand = realise(z_new, bs, p, mode)
        c_new = cand.coverage_m2(p)
        if not is_feasible(cand, bs, p) or c_new < history[-1]:
            log.debug("N=%d %s: iterate rejected (feasible=%s)", N, mode, is_feasible(cand, bs, p))
            break
        z, sol = z_new, cand
        history.append(c_new)
        if abs(history[-1] - history[-2]) <= eps * history[-1]:
            break
    sol.coverage_history = history
    return sol
