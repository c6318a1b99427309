"""Refraction solver (gprsar.forward.refraction) against brute force, the quartic and Snell's law."""

import math

import numpy as np
import pytest
from scipy.optimize import minimize, minimize_scalar

from gprsar.em import critical_angle
from gprsar.forward.refraction import (layer_arrays, leg_quantities, refraction_point, solve_q,
                                       travel_time)
from gprsar.scene import C0

CASES = [(1.5, 0.1, 0.0, 4.0), (1.5, 0.1, 0.5, 4.0), (1.3, 0.42, 1.75, 4.0), (1.7, 0.02, 1.0, 10.0),
         (1.5, 0.3, 3.0, 9.0), (0.2, 0.5, 0.05, 25.0)]


def _time(x, h, d, D, eps):
    return (math.hypot(x, h) + math.sqrt(eps) * math.hypot(D - x, d)) / C0


@pytest.mark.parametrize("h,d,D,eps", CASES)
def test_travel_time_matches_brute_force_minimum(h, d, D, eps):
    x = refraction_point(h, d, D, eps)
    if D == 0:
        assert x == 0.0
        return
    res = minimize_scalar(_time, bounds=(0.0, D), args=(h, d, D, eps), method="bounded",
                          options={"xatol": 1e-13, "maxiter": 500})
    assert abs(travel_time(h, d, D, eps) - res.fun) < 1e-16  # << 0.1 ps
    assert abs(x - res.x) < 1e-5


@pytest.mark.parametrize("h,d,D,eps", CASES[1:])
def test_refraction_point_solves_snell_and_the_quartic(h, d, D, eps):
    x = refraction_point(h, d, D, eps)
    n = math.sqrt(eps)
    # seed 000 eq. (1): sin(theta_air) = sqrt(eps) sin(theta_soil)
    assert x / math.hypot(x, h) == pytest.approx(n * (D - x) / math.hypot(D - x, d), rel=1e-10, abs=1e-13)
    # squared Snell's law gives a quartic in x: x^2 ((D-x)^2 + d^2) - eps (D-x)^2 (x^2 + h^2) = 0
    p1 = np.poly1d([1.0, 0.0, 0.0])
    u = np.poly1d([-1.0, D])
    quartic = p1 * (u * u + d * d) - eps * (u * u) * (p1 + h * h)
    roots = quartic.roots
    real = roots[(np.abs(roots.imag) < 1e-9) & (roots.real >= -1e-12) & (roots.real <= D + 1e-12)].real
    assert np.min(np.abs(real - x)) < 1e-8


def test_soil_angle_never_exceeds_critical_angle():
    eps = 4.0
    thc = critical_angle(eps)
    assert thc == pytest.approx(math.asin(0.5))
    for D in (0.1, 1.0, 10.0, 100.0):
        x = refraction_point(1.5, 0.1, D, eps)
        sin_soil = (D - x) / math.hypot(D - x, 0.1)
        assert sin_soil < math.sin(thc) + 1e-12
    with pytest.raises(ValueError):
        critical_angle(1.0)
    with pytest.raises(ValueError):
        refraction_point(-1.0, 0.1, 0.2, 4.0)


def test_two_layer_leg_matches_brute_force_over_two_interface_points():
    eps = np.array([4.0, 9.0])
    n, top, bot = layer_arrays(eps, np.array([0.15, 0.0]))
    h, depth, D = 1.4, 0.35, 0.9
    q = solve_q(D, h, depth, n, top, bot, 1.0, -1.0)
    tau, L, ca, ce, loss, Ts, Tp, n_end = leg_quantities(q, h, depth, n, top, bot, np.zeros(2), 1.0)

    def T(v):
        x1, x2 = v
        return (math.hypot(x1, h) + n[0] * math.hypot(x2 - x1, 0.15) + n[1] * math.hypot(D - x2, depth - 0.15)) / C0

    res = minimize(T, [0.5, 0.7], method="Nelder-Mead", options={"xatol": 1e-12, "fatol": 1e-22, "maxiter": 4000})
    assert abs(tau - res.fun) < 1e-13  # 0.1 ps
    assert n_end == pytest.approx(3.0)


def test_spreading_normal_incidence_and_homogeneous_limits():
    n, top, bot = layer_arrays(np.array([4.0]), np.array([0.0]))
    _, L, *_ = leg_quantities(0.0, 1.5, 0.2, n, top, bot, np.zeros(1), 1.0)
    assert L == pytest.approx(1.5 + 0.2 / 2.0)  # paraxial h + d/n
    n1, top1, bot1 = layer_arrays(np.array([1.0]), np.array([0.0]))
    q = solve_q(0.8, 1.0, 0.5, n1, top1, bot1, 1.0, -1.0)
    tau, L, *_ = leg_quantities(q, 1.0, 0.5, n1, top1, bot1, np.zeros(1), 1.0)
    R = math.hypot(0.8, 1.5)
    assert L == pytest.approx(R, rel=1e-9)
    assert tau == pytest.approx(R / C0, rel=1e-12)


def test_spreading_matches_ray_tube_finite_difference():
    n, top, bot = layer_arrays(np.array([4.0]), np.array([0.0]))
    h, d, D = 1.5, 0.2, 0.7
    q = solve_q(D, h, d, n, top, bot, 1.0, -1.0)
    _, L, ca, ce, *_ = leg_quantities(q, h, d, n, top, bot, np.zeros(1), 1.0)

    def X(theta):
        s = math.sin(theta)
        return h * math.tan(theta) + d * (s / 2) / math.sqrt(1 - s * s / 4)

    th = math.asin(q)
    e = 1e-6
    dX = (X(th + e) - X(th - e)) / (2 * e)
    assert L == pytest.approx(math.sqrt(X(th) * dX * ce / math.sin(th)), rel=1e-6)
