"""Refraction delays: exact Fermat solver and the (h, rho, z) table against Snell's law solved as a quartic."""

import numpy as np
import pytest

from gprsar.chain import height_shift
from gprsar.chain.refraction_table import RefractionTable, one_way_time_exact, refraction_offset
from gprsar.scene import C0


def snell_quartic_time(rho: float, h: float, d: float, eps_r: float) -> float:
    """Reference: interface point x from Snell's law squared, x^2 (d^2 + (rho-x)^2) = n^2 (rho-x)^2 (h^2 + x^2)."""
    n2 = eps_r
    P = np.polynomial.polynomial
    x = np.array([0.0, 1.0])
    u = np.array([rho, -1.0])  # rho - x
    lhs = P.polymul(P.polymul(x, x), P.polyadd([d * d], P.polymul(u, u)))
    rhs = n2 * P.polymul(P.polymul(u, u), P.polyadd([h * h], P.polymul(x, x)))
    coeffs = P.polysub(lhs, rhs)
    roots = np.roots(coeffs[::-1])
    real = roots[np.abs(roots.imag) < 1e-9].real
    cand = real[(real >= -1e-12) & (real <= rho + 1e-12)]
    if rho == 0.0 or cand.size == 0:
        cand = np.array([0.0])
    n = np.sqrt(eps_r)
    t = (np.hypot(h, cand) + n * np.hypot(d, rho - cand)) / C0
    return float(np.min(t))


def test_exact_solver_matches_snell_quartic():
    rng = np.random.default_rng(1)
    for eps_r in (1.0, 4.0, 9.0):
        rho = rng.uniform(0.0, 2.0, 60)
        h = rng.uniform(0.3, 2.0, 60)
        d = rng.uniform(0.001, 0.5, 60)
        t = one_way_time_exact(rho, h, -d, eps_r)
        ref = np.array([snell_quartic_time(*a, eps_r) for a in zip(rho, h, d)])
        assert np.max(np.abs(t - ref)) < 1e-16


def test_exact_solver_closed_forms():
    # free space: straight line; vertical incidence: h/c + n d/c; point above the surface: straight in air
    assert one_way_time_exact(1.0, 1.5, -0.3, 1.0) == pytest.approx(np.hypot(1.0, 1.8) / C0, rel=1e-12)
    assert one_way_time_exact(0.0, 1.5, -0.3, 4.0) == pytest.approx((1.5 + 2 * 0.3) / C0, rel=1e-12)
    assert one_way_time_exact(0.7, 1.5, 0.2, 4.0) == pytest.approx(np.hypot(0.7, 1.3) / C0, rel=1e-12)


def test_table_error_bound_over_used_range():
    z = -0.01 * np.arange(41)  # the IED image's 41 slices
    tab = RefractionTable.build(eps_r=4.0, rho_max=1.6, h_min=1.3, h_max=1.7, z=z)
    rng = np.random.default_rng(2)
    rho = rng.uniform(0.0, 1.6, 400)
    h = rng.uniform(1.3, 1.7, 400)
    # on the z nodes (what backprojection uses) and between them (trilinear)
    zk = rng.choice(z, 400)
    zoff = rng.uniform(-0.40, 0.0, 400)
    err_on = np.abs(tab.one_way_time(rho, h, zk) - one_way_time_exact(rho, h, zk, 4.0))
    err_off = np.abs(tab.one_way_time(rho, h, zoff) - one_way_time_exact(rho, h, zoff, 4.0))
    ref = np.array([snell_quartic_time(r, hh, -zz, 4.0) for r, hh, zz in zip(rho[:50], h[:50], zk[:50])])
    err_quartic = np.abs(tab.one_way_time(rho[:50], h[:50], zk[:50]) - ref)
    assert err_on.max() < 0.1e-12
    assert err_quartic.max() < 0.1e-12
    assert err_off.max() < 2e-12


def test_one_bisection_solver_serves_the_height_shift_and_the_times():
    # the chain has one refraction-point solver: the height shift's range and angle use the same function
    assert height_shift.refraction_offset is refraction_offset
    rng = np.random.default_rng(5)
    rho, h, d = rng.uniform(0.0, 2.0, 200), rng.uniform(0.3, 2.0, 200), rng.uniform(0.0, 0.5, 200)
    t = one_way_time_exact(rho, h, -d, 4.0)
    t_rt = height_shift.refracted_range(h, d, rho, 4.0) / C0  # 60 bisection steps against the table's 50
    np.testing.assert_allclose(t, t_rt, rtol=1e-15, atol=0.0)
    # normal incidence: the refraction point is the antenna foot; free space: it lies on the straight line
    assert np.all(refraction_offset(h, d, 0.0, 4.0) == 0.0)
    np.testing.assert_allclose(refraction_offset(h, d, rho, 1.0), rho * h / (h + d), rtol=0, atol=1e-14)
    with pytest.raises(ValueError, match="eps_r"):
        refraction_offset(1.0, 0.1, 0.5, float("nan"))


def test_table_rejects_bad_input():
    z = np.array([0.0, -0.1])
    with pytest.raises(ValueError, match="h_min"):
        RefractionTable.build(4.0, 1.0, 0.0, 1.5, z)
    with pytest.raises(ValueError, match="eps_r"):
        one_way_time_exact(1.0, 1.0, -0.1, 0.5)
    tab = RefractionTable.build(4.0, 1.0, 1.4, 1.6, z)
    with pytest.raises(ValueError, match="outside the table"):
        tab.one_way_time(2.0, 1.5, -0.05)
    with pytest.raises(ValueError, match="z outside"):
        tab.one_way_time(0.5, 1.5, -0.5)
