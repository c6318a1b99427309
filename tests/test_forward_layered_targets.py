"""Layered target interiors (a real mine's pressure plate, air gap and charge): one face per interface with the
primary-reflection amplitudes and delays of closed form, the homogeneous target as the one-layer case, and the
scenario keys that give them (validated, every problem named)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gprsar.config.validator import ConfigError
from gprsar.forward.synthesize import synthesize
from gprsar.forward.targets import target_scatterers
from gprsar.radar.config import RadarConfig
from gprsar.scene import C0, Scene, SoilLayer, Target
from scenarios.schema import load_scenario

SOIL = Scene(layers=(SoilLayer(eps_r=4.0, sigma=0.0),))
PLATE_GAP_CHARGE = ((0.004, 6.0), (0.008, 1.0), (0.034, 4.5))  # rubber plate, air gap, charge [m, eps_r]


def mine(**kw) -> Target:
    """A 11 cm disk, top 3 cm deep, 4.6 cm thick."""
    return Target("mine", "disk", 0.0, 0.0, 0.03, material="dielectric", eps_r=3.0, diameter=0.11,
                  height=0.046, **kw)


def faces(t: Target):
    """Per face (top to bottom): depth below the top [m], amplitude, extra delay [s] (first facet)."""
    s = target_scatterers(SOIL, t, 0, 0.01, 1.5e9)
    z = np.round(s.z, 9)
    out = []
    for zz in sorted(set(z), reverse=True):
        k = np.flatnonzero(z == zz)[0]
        out.append((round(-0.03 - zz, 9), float(s.amp[k]), float(s.extra_tau[k])))
    return out, s


def test_faces_are_the_interfaces_with_closed_form_primaries():
    got, s = faces(mine(interior=PLATE_GAP_CHARGE))
    n = [2.0, math.sqrt(6.0), 1.0, math.sqrt(4.5), 2.0]
    depths = [0.0, 0.004, 0.012, 0.046]
    trans, tau = 1.0, 0.0
    assert len(got) == 4
    for k, (d, amp, extra) in enumerate(got):
        g = (n[k] - n[k + 1]) / (n[k] + n[k + 1])
        assert d == pytest.approx(depths[k], abs=1e-9)
        assert amp == pytest.approx(g * trans, rel=1e-12) and extra == pytest.approx(tau, abs=1e-18)
        if k < 3:
            h = depths[k + 1] - depths[k]
            trans *= 1 - g * g
            tau += 2 * h * (n[k + 1] - 2.0) / C0
    # the air gap's two faces are the strong ones, of opposite sign: soil eps 4 over a rubber plate is -0.10
    assert got[1][1] > 0.4 and got[2][1] < -0.25 and abs(got[0][1]) < 0.11
    assert np.all(s.owner == 0) and s.size == 4 * (s.size // 4)


def test_homogeneous_target_is_the_one_layer_case():
    plain = mine()
    one = mine(interior=((0.046, 3.0),))
    split = mine(interior=((0.020, 3.0), (0.026, 3.0)))  # an interface between equal media echoes nothing
    a, b, c = (target_scatterers(SOIL, t, 0, 0.01, 1.5e9) for t in (plain, one, split))
    for name in ("x", "y", "z", "amp", "extra_tau", "extra_loss", "area"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
        assert np.allclose(getattr(a, name), getattr(c, name), rtol=1e-12, atol=1e-15), name
    radar = RadarConfig(array="single-1x2", waveform="ricker", ricker_fc=1.5e9, n_samples=400, dt=10e-12,
                        snr_db=math.inf, coupling=False)
    tx, rx = np.array([[0.0, -0.02, 0.3]]), np.array([[0.0, 0.02, 0.3]])
    ya = synthesize(dataclasses.replace(SOIL, targets=(plain,)), radar, None, tx, rx, None).samples
    yc = synthesize(dataclasses.replace(SOIL, targets=(split,)), radar, None, tx, rx, None).samples
    assert np.allclose(ya, yc, rtol=0, atol=1e-6 * np.abs(ya).max())


def test_an_air_gap_echoes_far_stronger_than_the_plain_disk():
    """The reason for the layered interior (issue 14): gprMax's PMN model echoes 11 dB above an eps 3 disk."""
    radar = RadarConfig(array="single-1x2", waveform="ricker", ricker_fc=1.5e9, n_samples=400, dt=10e-12,
                        snr_db=math.inf, coupling=False)
    tx, rx = np.array([[0.0, -0.02, 0.3]]), np.array([[0.0, 0.02, 0.3]])
    bare = synthesize(SOIL, radar, None, tx, rx, None).samples[0]
    peak = {}
    for key, t in (("plain", mine()), ("layered", mine(interior=PLATE_GAP_CHARGE))):
        y = synthesize(dataclasses.replace(SOIL, targets=(t,)), radar, None, tx, rx, None).samples[0] - bare
        peak[key] = float(np.abs(y).max())
    assert 20 * math.log10(peak["layered"] / peak["plain"]) > 8.0, peak


BASE = dict(label="m", shape="disk", material="dielectric", eps_r=3.0, x=1.0, y=1.0, depth=0.03,
            diameter=0.11, height=0.046)


def _load(target: dict):
    return load_scenario("scenarios/regress-small.toml", {"targets": [target]})


def test_scenario_keys_build_the_interior_and_refuse_bad_ones():
    s = _load(BASE | {"interior_thickness": [0.004, 0.008, 0.034], "interior_eps_r": [6.0, 1.0, 4.5]})
    assert s.scene.targets[0].interior == PLATE_GAP_CHARGE
    bad = [({"interior_thickness": [0.004, 0.008]}, "interior_eps_r"),
           ({"interior_thickness": [0.004, 0.008], "interior_eps_r": [6.0]}, "one eps_r per interior layer"),
           ({"interior_thickness": [0.004, 0.008], "interior_eps_r": [6.0, 1.0]}, "summing to height"),
           ({"interior_thickness": [0.046], "interior_eps_r": [0.5]}, "1 <= x <= 81"),
           ({"material": "metal", "eps_r": None, "interior_thickness": [0.046], "interior_eps_r": [3.0]},
            "dielectric target only")]
    for extra, words in bad:
        t = {k: v for k, v in (BASE | extra).items() if v is not None}
        with pytest.raises(ConfigError, match=words):
            _load(t)
    sphere = {k: v for k, v in BASE.items() if k != "height"} | {"shape": "sphere", "interior_thickness": [0.11],
                                                                    "interior_eps_r": [3.0]}
    with pytest.raises(ConfigError, match="disk, box or standing cylinder"):
        _load(sphere)
