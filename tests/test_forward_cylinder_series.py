"""Checks of gprsar.forward.cylinder_series (PEC cylinder backscatter) and of its use in the synthesis."""

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import h2vp, hankel2, jv, jvp

from gprsar.forward.cylinder_series import (correction_spectrum, exact_backscatter, exact_over_po, po_backscatter,
                                            series_terms)
from gprsar.forward.synthesize import synthesize
from gprsar.forward.targets import target_scatterers
from gprsar.radar.config import RadarConfig
from gprsar.scene import C0, Scene, SoilLayer, Target

EULER_GAMMA = 0.5772156649015329


def _slow_series(x: float, pol: str, n_max: int) -> complex:
    """Obvious reference: sum over n = -n_max..n_max with both signs of n written out."""
    tot = 0j
    for n in range(-n_max, n_max + 1):
        if pol == "tm":
            tot += (-1.0) ** n * jv(n, x) / hankel2(n, x)
        else:
            tot += (-1.0) ** n * jvp(n, x) / h2vp(n, x)
    return -tot if pol == "tm" else tot


@pytest.mark.parametrize("pol", ["tm", "te"])
def test_series_matches_slow_reference_and_has_converged(pol):
    x = np.array([0.3, 1.0, 1.54, 2.0, 3.85, 12.0])
    got = exact_backscatter(x, pol)
    for xi, g, nt in zip(x, got, series_terms(x)):
        ref = _slow_series(float(xi), pol, int(nt) + 15)
        assert abs(g - ref) <= 1e-10 * abs(ref)
        fewer = _slow_series(float(xi), pol, int(nt) - 3)
        assert abs(fewer - ref) <= 1e-6 * abs(ref)  # the tail beyond the truncation is negligible


def test_po_closed_form_equals_the_po_integral():
    for x in (0.2, 1.0, 2.5, 7.0):
        re = quad(lambda p: math.cos(p) * math.cos(2 * x * math.cos(p)), -math.pi / 2, math.pi / 2, limit=200)[0]
        im = quad(lambda p: math.cos(p) * math.sin(2 * x * math.cos(p)), -math.pi / 2, math.pi / 2, limit=200)[0]
        assert po_backscatter(x) == pytest.approx(-(x / 2) * (re + 1j * im), rel=1e-9)


@pytest.mark.parametrize("pol", ["tm", "te"])
def test_high_ka_limit_is_physical_optics_and_go(pol):
    x = np.array([60.0, 200.0])
    r = exact_over_po(x, pol)
    assert np.all(np.abs(np.abs(r) - 1) < 0.01) and np.all(np.abs(np.angle(r)) < 0.02)
    assert np.abs(r[1] - 1) < np.abs(r[0] - 1)  # converges
    go = -(np.sqrt(np.pi * x) / 2) * np.exp(1j * (2 * x - np.pi / 4))
    assert np.allclose(exact_backscatter(x, pol), go, rtol=0.02)
    assert np.allclose(po_backscatter(x), go, rtol=0.02)
    # backscatter width 4 |T|^2 / k -> pi a
    assert 4 * abs(exact_backscatter(200.0, pol)) ** 2 / 200.0 == pytest.approx(np.pi, rel=0.01)


def test_rayleigh_limits():
    x = 1e-3
    tm = exact_backscatter(x, "tm")
    assert tm == pytest.approx(-1.0 / (1.0 - 1j * (2 / np.pi) * (np.log(x / 2) + EULER_GAMMA)), rel=1e-4)
    assert exact_backscatter(x, "te") == pytest.approx(-3j * np.pi * x**2 / 4, rel=1e-4)
    assert po_backscatter(x) == pytest.approx(-x, rel=2e-3)  # next term: j pi x^2 / 2


def test_resonance_region_differs_from_po_and_bad_input_raises():
    r = exact_over_po(np.array([1.0, 1.5, 2.0]), "te")
    assert np.min(np.abs(r)) < 0.8  # TE creeping-wave interference
    f = np.array([0.0, 1e9])
    c = correction_spectrum(f, 0.02, 2.0, "tm")
    assert c[0] == 1.0 and c[1] == exact_over_po(2 * np.pi * 1e9 * 2.0 * 0.02 / C0, "tm")
    with pytest.raises(ValueError, match="ka"):
        exact_backscatter(0.0, "tm")
    with pytest.raises(ValueError, match="polarisation"):
        exact_backscatter(1.0, "h")
    with pytest.raises(ValueError, match="radius"):
        correction_spectrum(f, 0.0, 2.0, "tm")


def test_lying_metal_cylinder_facets_carry_the_series_fields():
    sc = Scene(layers=(SoilLayer(eps_r=4.0),))
    c = target_scatterers(sc, Target("c", "cylinder", 0.0, 0.0, 0.1, material="metal", diameter=0.06, length=0.5),
                          0, 0.01, 2e9)
    assert np.all(c.pec_cyl_radius == 0.03) and np.all(c.n_host == 2.0) and np.all(c.rho == 1.0)
    d = target_scatterers(sc, Target("d", "cylinder", 0.0, 0.0, 0.1, material="dielectric", eps_r=3.0,
                                     diameter=0.06, length=0.5), 0, 0.01, 2e9)
    assert np.all(d.pec_cyl_radius == 0.0)
    s = c.take(np.arange(3))
    assert s.size == 3 and s.pec_cyl_radius.size == 3 and s.kind.dtype == np.int8


RICKER = RadarConfig(waveform="ricker", ricker_fc=1.5e9, coupling=False, snr_db=float("inf"), dt=5e-12,
                     n_samples=1600)


def _rod_echo(diameter: float, yaw_deg: float) -> np.ndarray:
    sc = Scene(layers=(SoilLayer(eps_r=6.0),),
               targets=(Target("r", "cylinder", 0.0, 0.0, 0.08, material="metal", diameter=diameter, length=1.5,
                               yaw_deg=yaw_deg),))
    tx = np.array([[0.0, -0.02, 0.15]])
    rx = np.array([[0.0, 0.02, 0.15]])
    empty = Scene(layers=sc.layers)
    return synthesize(sc, RICKER, None, tx, rx).samples[0] - synthesize(empty, RICKER, None, tx, rx).samples[0]


def test_synthesis_applies_the_exact_over_po_ratio_per_polarisation(monkeypatch):
    import gprsar.forward.synthesis_setup as synth_setup

    t = RICKER.t0 + RICKER.dt * np.arange(RICKER.n_samples)
    f = np.fft.rfftfreq(t.size, RICKER.dt)
    exact = {(d, yaw): _rod_echo(d, yaw) for d, yaw in ((0.04, 0.0), (0.04, 90.0), (0.4, 0.0))}
    # the same echoes with the series correction disabled (ratios forced to 1): plain PO
    monkeypatch.setattr(synth_setup, "correction_spectrum", lambda fr, a, n, pol: np.ones(np.shape(fr), complex))
    po = {key: _rod_echo(*key) for key in exact}
    # thin rod (ka ~ 1.5) along the polarisation (TM, yaw 0) and across it (TE, yaw 90): the synthesised echo is
    # the PO echo filtered by the series ratio of its polarisation
    for yaw, pol in ((0.0, "tm"), (90.0, "te")):
        y, y_po = exact[(0.04, yaw)], po[(0.04, yaw)]
        expect = np.fft.irfft(np.fft.rfft(y_po) * correction_spectrum(f, 0.02, math.sqrt(6.0), pol), t.size)
        assert np.max(np.abs(y - expect)) < 1e-3 * np.max(np.abs(y))
        assert np.max(np.abs(y - y_po)) > 0.05 * np.max(np.abs(y))  # resonance region: a visible change
    # a large pipe (ka ~ 15 at 1.5 GHz) is nearly PO
    big, big_po = exact[(0.4, 0.0)], po[(0.4, 0.0)]
    assert np.max(np.abs(big - big_po)) < 0.05 * np.max(np.abs(big_po))
