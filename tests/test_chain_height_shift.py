"""Height shift (seed 000 Sec. 3.1.1): refraction geometry, range error (Fig. 4-5), trace shifting."""

import numpy as np
import pytest
from helpers_chain_synth import optical_leg, pulses

from gprsar.chain.height_shift import (height_shift_range_error, incidence_angle, refracted_range,
                                       shift_margin, shift_to_height)
from gprsar.em import critical_angle
from gprsar.scene import C0


def test_refracted_range_matches_brute_force_fermat():
    rng = np.random.default_rng(3)
    h = rng.uniform(1.0, 2.0, 50)
    d = rng.uniform(0.01, 0.5, 50)
    dist = rng.uniform(0.0, 1.5, 50)
    ours = refracted_range(h, d, dist, 4.0)
    ref = np.array([optical_leg(np.array([[0.0, 0.0, hi]]), np.array([di, 0.0, -de]), 4.0)[0]
                    for hi, de, di in zip(h, d, dist)])
    np.testing.assert_allclose(ours, ref, atol=1e-6)


def test_normal_incidence_range_and_critical_angle():
    assert refracted_range(1.5, 0.2, 0.0, 4.0) == pytest.approx(1.5 + 2.0 * 0.2)
    assert critical_angle(4.0) == pytest.approx(np.pi / 6)
    # far off-nadir the angle in air tends to 90 deg while the soil angle stays below the critical angle
    a = incidence_angle(1.5, 0.1, 100.0, 4.0)
    assert a > np.radians(80)


def test_height_shift_error_below_1cm_seed000_fig5():
    """sigma_h = 0.06 m around h = 1.5 m, D = 1 m (horizontal distance D/2), eps_r = 4, depths 0.02-0.42 m."""
    rng = np.random.default_rng(0)
    dh = rng.normal(0.0, 0.06, 100_000)
    depth = rng.uniform(0.02, 0.42, 100_000)
    err = height_shift_range_error(1.5, dh, depth, 0.5, 4.0)
    assert np.mean(err < 0.01) > 0.999
    grid_dh = np.linspace(-0.15, 0.15, 31)[:, None]  # +-2.5 sigma
    grid_d = np.linspace(0.02, 0.42, 41)[None, :]
    e = height_shift_range_error(1.5, grid_dh, grid_d, 0.5, 4.0)
    assert e.max() < 0.01
    assert np.all(height_shift_range_error(1.5, 0.0, grid_d, 0.5, 4.0) < 1e-9)
    # Fig. 4 trends: grows with |dh|, larger below h than above, decreases with depth, grows with D
    assert e[0, 0] > e[5, 0] > e[10, 0]
    assert e[0, 0] > e[-1, 0]
    assert e[0, 0] > e[0, -1]
    assert height_shift_range_error(1.5, -0.15, 0.1, 0.875, 4.0) > height_shift_range_error(1.5, -0.15, 0.1, 0.5, 4.0)


def test_shift_to_height_moves_echo_to_reference_height():
    dt, t0, nt, h_ref = 50e-12, 5e-9, 400, 1.5
    h = np.array([1.40, 1.50, 1.62, 1.77])
    a = 0.2
    tx_like = np.hypot(h, a)
    traces = pulses(2 * tx_like / C0, np.ones(4), nt, dt, t0, 1e9, 3e9)
    out, t0s, valid = shift_to_height(traces, dt, t0, h, h_ref, a, max_dev=0.25)
    m = shift_margin(0.25, dt)
    assert t0s == pytest.approx(t0 + m * dt)
    assert valid.tolist() == [True, True, True, False]
    expect = pulses(np.full(4, 2 * np.hypot(h_ref, a) / C0), np.ones(4), nt, dt, t0, 1e9, 3e9)[:, m:nt - m]
    np.testing.assert_allclose(out[:3], expect[:3], atol=2e-3 * np.abs(expect).max())
    assert np.all(out[3] == 0)


def test_shift_to_height_rejects_short_traces():
    with pytest.raises(ValueError, match="too short"):
        shift_to_height(np.zeros((2, 10), np.float32), 50e-12, 0.0, np.ones(2), 1.0, 0.0, max_dev=0.3)
