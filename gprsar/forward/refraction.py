"""Refraction of rays through the air-soil interface and flat soil layers (seed 000 Sec. 3.1.1, eq. 1-2).

A ray from an antenna at height h above a flat horizontal interface to a point at depth d below it, horizontal
distance D away, obeys Snell's law (seed eq. 1). We solve it in ray-parameter form: with q = sin(theta_air)
(the horizontal slowness times c), the horizontal offset is

    X(q) = h q / sqrt(1 - q^2) + sum_i d_i (q/n_i) / sqrt(1 - q^2/n_i^2)

(d_i the part of the path inside layer i of index n_i = sqrt(eps_r_i)). X is strictly increasing and convex on
[0, 1), so the root of X(q) = D is found by Newton's method safeguarded by bisection on the bracket
[0, D/sqrt(D^2 + h^2)] (the air term alone reaches D there). We iterate to |X - D| < 1e-12 m: this is the exact
solution of the quartic of the single-layer case (eq. 1) to machine precision, and because the travel time is
stationary with respect to the refraction point the delay error is far below 1e-18 s. In the soil the angle
never exceeds the critical angle asin(1/n) (eq. 2, `gprsar.em.critical_angle`), as q < 1.

This solver stays apart from the imaging chain's (`gprsar.chain.refraction_table.refraction_offset`, a
bisection) on purpose: the forward model makes the data the chain is scored on, so it must not be validated
with, or share code with, the chain. Only the closed-form critical angle has one neutral owner (`gprsar.em`).

Quantities per leg: delay tau = sum_i n_i s_i / c (s_i the path length in segment i), geometric spreading
L = sqrt((X/q) (dX/dq) cos(theta_air) cos(theta_end)) (the ray-tube spreading of a point source through flat
layers; L = h + sum d_i/n_i at normal incidence, which is the paraxial spreading of the issue), path lengths per
layer (for conductivity losses) and the Fresnel transmission through every interface crossed (co-polar, the
s and p coefficients weighted by the polarisation's share, see layered_media).
Approximation: interfaces are horizontal planes (the terrain's local height above the scatterer is used).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from gprsar.scene import C0

NEWTON_TOL = 1e-12  # |X(q) - D| at convergence [m]
NEWTON_MAXIT = 80


@numba.njit(cache=True)
def leg_offset(q, h_air, depth, n_lay, top_lay, bot_lay, mult):
    """Horizontal offset X [m] and dX/dq [m] of a ray of parameter q (air h_air, down to `depth` [m])."""
    cq = math.sqrt(1.0 - q * q)
    X = h_air * q / cq
    dX = h_air / (cq * cq * cq)
    for i in range(n_lay.size):
        if depth <= top_lay[i]:
            break
        seg = mult * (min(depth, bot_lay[i]) - top_lay[i])
        s = q / n_lay[i]
        c = math.sqrt(1.0 - s * s)
        X += seg * s / c
        dX += seg / (n_lay[i] * c * c * c)
    return X, dX


@numba.njit(cache=True)
def solve_q(D, h_air, depth, n_lay, top_lay, bot_lay, mult, q0):
    """Ray parameter q = sin(theta_air) [-] with X(q) = D [m]; q0 < 0 picks a straight-line start."""
    if D <= 0.0:
        return 0.0
    hi = D / math.sqrt(D * D + h_air * h_air)
    lo = 0.0
    if q0 < 0.0 or q0 >= hi:
        q = D / math.sqrt(D * D + (h_air + mult * depth) ** 2)
    else:
        q = q0
    for _ in range(NEWTON_MAXIT):
        X, dX = leg_offset(q, h_air, depth, n_lay, top_lay, bot_lay, mult)
        f = X - D
        if abs(f) < NEWTON_TOL:
            return q
        if f > 0.0:
            hi = q
        else:
            lo = q
        qn = q - f / dX
        if qn <= lo or qn >= hi:
            qn = 0.5 * (lo + hi)
        q = qn
    return q


@numba.njit(cache=True)
def leg_quantities(q, h_air, depth, n_lay, top_lay, bot_lay, alpha_lay, mult):
    """(tau [s], L [m], cos_air, cos_end, loss [Np], T_s, T_p, n_end) of the ray of parameter q.

    T_s, T_p are the products of the downward transmission coefficients (for mult = 2, down and back up).
    The upward product of a single leg is T * n_end cos_end / cos_air (the ratios telescope).
    """
    cq = math.sqrt(1.0 - q * q)
    tau = h_air / (cq * C0)
    X = h_air * q / cq
    dX = h_air / (cq * cq * cq)
    loss = 0.0
    Ts = 1.0
    Tp = 1.0
    n_prev = 1.0
    c_prev = cq
    c_end = cq
    for i in range(n_lay.size):
        if depth <= top_lay[i]:
            break
        n = n_lay[i]
        s = q / n
        c = math.sqrt(1.0 - s * s)
        # transmission n_prev -> n (one way; `mult` = 2 means down and back up)
        ts = 2.0 * n_prev * c_prev / (n_prev * c_prev + n * c)
        tp = 2.0 * n_prev * c_prev / (n * c_prev + n_prev * c)
        if mult == 2.0:
            ts *= 2.0 * n * c / (n * c + n_prev * c_prev)
            tp *= 2.0 * n * c / (n_prev * c + n * c_prev)
        Ts *= ts
        Tp *= tp
        seg = mult * (min(depth, bot_lay[i]) - top_lay[i])
        path = seg / c
        tau += n * path / C0
        loss += alpha_lay[i] * path
        X += seg * s / c
        dX += seg / (n * c * c * c)
        n_prev = n
        c_prev = c
        c_end = c
    if mult == 2.0:
        c_end = cq
    if q < 1e-9:
        L = dX
    else:
        L = math.sqrt((X / q) * dX * cq * c_end)
    return tau, L, cq, c_end, loss, Ts, Tp, n_prev


def layer_arrays(eps_r: np.ndarray, thickness: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n, top depth, bottom depth) [-, m, m] arrays of a layer stack; the last layer is a half-space."""
    eps_r = np.asarray(eps_r, dtype=np.float64)
    if np.any(eps_r < 1.0):
        raise ValueError(f"layer eps_r must be >= 1, got {eps_r}")
    thickness = np.asarray(thickness, dtype=np.float64)
    top = np.concatenate([[0.0], np.cumsum(thickness[:-1])]) if eps_r.size > 1 else np.zeros(1)
    bot = np.concatenate([top[1:], [np.inf]])
    return np.sqrt(eps_r), top, bot


def refraction_point(h: float, d: float, D: float, eps_r: float) -> float:
    """Horizontal distance [m] from the antenna to the refraction point (seed eq. 1) for a half-space soil."""
    if h <= 0 or d < 0 or D < 0:
        raise ValueError(f"need h > 0, d >= 0, D >= 0; got h={h}, d={d}, D={D}")
    n, top, bot = layer_arrays(np.array([eps_r]), np.array([0.0]))
    q = solve_q(float(D), float(h), float(d), n, top, bot, 1.0, -1.0)
    return h * q / math.sqrt(1.0 - q * q)


def travel_time(h: float, d: float, D: float, eps_r: float) -> float:
    """One-way travel time [s] from an antenna at height h [m] to a point at depth d [m], D [m] away."""
    x = refraction_point(h, d, D, eps_r)
    return (math.hypot(x, h) + math.sqrt(eps_r) * math.hypot(D - x, d)) / C0
