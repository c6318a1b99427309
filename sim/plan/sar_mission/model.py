"""Seed 002 Sec. II: slot sets, trajectory C1-C4 / eq. 10-11, coverage, data rate, SNR, link rate, battery."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim.plan.sar_mission.params import C_LIGHT, SarParams


def sweep_starts(N: int, M: int) -> np.ndarray:
    """Set A^c of eq. 3: the 1-based first slots of the N sweeps."""
    return np.arange(N) * M + 1


def in_set_A(N: int, M: int) -> np.ndarray:
    """Boolean mask over slots 1..NM: True where the slot is in set A of eq. 2."""
    k = np.arange(1, N * M + 1)
    return (k - 1) % M != 0


def y_positions(N: int, p: SarParams) -> np.ndarray:
    """Azimuth positions y(n) of eq. 10-11 for n = 1..NM (m)."""
    c = np.tile(np.concatenate([np.ones(p.M), -np.ones(p.M)]), (N + 1) // 2)[: N * p.M]
    y = np.zeros(N * p.M)
    y[1:] = np.cumsum(c[:-1]) * p.delta_y_m
    return y


def x_from_z(z_sweeps: np.ndarray, p: SarParams) -> np.ndarray:
    """Range positions of each sweep from the sweep altitudes by C1 (eq. 4) and C2 (eq. 5) (m)."""
    t1, t2 = math.tan(p.theta1), math.tan(p.theta2)
    x = np.empty_like(z_sweeps, dtype=float)
    x[0] = -t1 * z_sweeps[0]
    for k in range(1, len(z_sweeps)):
        x[k] = x[k - 1] + z_sweeps[k - 1] * t2 - z_sweeps[k] * t1
    return x


def required_rate_bps(z: np.ndarray, p: SarParams) -> np.ndarray:
    """SAR data rate R_min of eq. 14 (bit/s) at altitude z (m)."""
    return p.B_r_hz * (2.0 * z * p.omega / C_LIGHT + p.tau_p_s) * p.prf_hz


def radar_snr(P_sar: np.ndarray, z: np.ndarray, p: SarParams) -> np.ndarray:
    """Radar SNR of eq. 16 (linear), with the lumped beta of Table I (which holds 1/SNR_min, eq. 23)."""
    return P_sar * p.beta_w_inv_m3 * p.snr_min / z**3


def link_rate_bps(P_com: np.ndarray, d: np.ndarray, p: SarParams) -> np.ndarray:
    """Air-to-ground LoS rate R of eq. 18 (bit/s)."""
    return p.B_c_hz * np.log2(1.0 + P_com * p.gamma / d**2)


def min_comm_power_w(z: np.ndarray, d: np.ndarray, p: SarParams) -> np.ndarray:
    """Smallest P_com meeting C8 with equality (eq. 24) (W)."""
    return (2.0 ** (p.log2_A + p.alpha_per_m * z) - 1.0) * d**2 / p.gamma


@dataclass
class SarSolution:
    """A per-slot mission: trajectory, powers and battery for slots n = 1..NM (SI units)."""

    N: int
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    P_sar: np.ndarray
    P_com: np.ndarray
    q: np.ndarray
    coverage_history: list[float] = field(default_factory=list)

    def coverage_m2(self, p: SarParams) -> float:
        """Ground coverage C of eq. 13 (m^2)."""
        return float(np.sum(p.delta_y_m * self.z * p.swath_per_m))


def expand(z_sweeps: np.ndarray, P_sar_sweeps: np.ndarray, P_com: np.ndarray | None, bs: np.ndarray,
           p: SarParams) -> SarSolution:
    """Per-slot solution from per-sweep altitudes and radar powers; P_com None = the least that meets C8."""
    N = len(z_sweeps)
    x = np.repeat(x_from_z(np.asarray(z_sweeps, float), p), p.M)
    z = np.repeat(np.asarray(z_sweeps, float), p.M)
    y = y_positions(N, p)
    d = np.sqrt((x - bs[0]) ** 2 + (y - bs[1]) ** 2 + (z - bs[2]) ** 2)
    pc = min_comm_power_w(z, d, p) if P_com is None else np.broadcast_to(np.asarray(P_com, float), z.shape).copy()
    ps = np.repeat(np.asarray(P_sar_sweeps, float), p.M)
    q = np.empty(N * p.M)
    q[0] = p.q_start_j
    q[1:] = p.q_start_j - np.cumsum(p.delta_t_s * (pc + ps + p.P_prop_w))[:-1]
    return SarSolution(N, x, y, z, ps, pc, q)


def constraint_violations(sol: SarSolution, bs: np.ndarray, p: SarParams) -> dict[str, float]:
    """Largest relative violation of each ORIGINAL constraint C1-C11 of (P.1) (0 = met)."""
    t1, t2 = math.tan(p.theta1), math.tan(p.theta2)
    x, y, z, ps, pc, q = sol.x, sol.y, sol.z, sol.P_sar, sol.P_com, sol.q
    starts = sweep_starts(sol.N, p.M) - 1  # 0-based A^c
    a_mask = in_set_A(sol.N, p.M)
    # C3-C5 read as "value(n) = value(n-1) for n in A" (eq. 6-7 as printed clash with C2 at n = kM; README)
    idx_a = np.nonzero(a_mask)[0] - 1  # 0-based n-1 for each n in A
    scale_x = max(1.0, float(np.max(np.abs(x))))
    v: dict[str, float] = {}
    v["C1"] = abs(x[0] + t1 * z[0]) / scale_x
    c2 = [abs(x[n] - (x[n - 1] + z[n - 1] * t2 - z[n] * t1)) for n in starts[1:]]
    v["C2"] = max(c2, default=0.0) / scale_x
    v["C3"] = float(np.max(np.abs(x[idx_a + 1] - x[idx_a]), initial=0.0)) / scale_x
    v["C4"] = float(np.max(np.abs(z[idx_a + 1] - z[idx_a]), initial=0.0)) / p.z_max_m
    v["C5"] = float(np.max(np.abs(ps[idx_a + 1] - ps[idx_a]), initial=0.0)) / p.P_sar_max_w
    v["C6"] = float(max(np.max(p.z_min_m - z), np.max(z - p.z_max_m), 0.0)) / p.z_max_m
    v["C7"] = float(max(np.max(1.0 - radar_snr(ps, z, p) / p.snr_min), 0.0))
    d = np.sqrt((x - bs[0]) ** 2 + (y - bs[1]) ** 2 + (z - bs[2]) ** 2)
    need = required_rate_bps(z, p) + p.R_sl_bps
    v["C8"] = float(max(np.max(1.0 - link_rate_bps(pc, d, p) / need), 0.0))
    v["C9"] = float(max(np.max(-ps) / p.P_sar_max_w, np.max(ps / p.P_sar_max_w - 1.0),
                        np.max(-pc) / p.P_com_max_w, np.max(pc / p.P_com_max_w - 1.0), 0.0))
    v["C10"] = float(max(abs(q[0] - p.q_start_j) / p.q_start_j, np.max(-q) / p.q_start_j, 0.0))
    q_next = q[:-1] - p.delta_t_s * (pc[:-1] + ps[:-1] + p.P_prop_w)
    v["C11"] = float(np.max(np.abs(q[1:] - q_next), initial=0.0)) / p.q_start_j
    return v
