"""Closed-form checks of gprsar.forward.noise_floor: kTB, the image-source radar equation, averaging gain, and
the synthesised noise against the predicted surface-echo-to-noise ratio."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from gprsar.forward import noise_floor as nf
from gprsar.forward.synthesize import synthesize
from gprsar.forward.waveforms import BAND_TAPER, pulse_spectrum
from gprsar.radar.array_presets import array_preset
from gprsar.radar.averaging import averaging
from gprsar.radar.config import RadarConfig
from gprsar.scene import C0, Scene, SoilLayer
from scenarios.schema import ConfigError, load_scenario, scenario_to_toml

# the Ilmsens-class set-up of the scenarios/README.md noise section
RADAR_EQ = RadarConfig(coupling=False, noise="radar-equation", mseq_clock=13.312e9, mseq_order=9)


def test_ktb_is_minus_174_dbm_per_hz_and_scales_with_bandwidth_and_noise_figure():
    p = nf.thermal_noise_power(1.0)
    assert 10 * math.log10(p / 1e-3) == pytest.approx(-173.98, abs=0.01)  # k T0 at 290 K, 1 Hz
    assert nf.thermal_noise_power(2e9, 10.0) == pytest.approx(1.380649e-23 * 290 * 2e9 * 10, rel=1e-12)
    assert nf.thermal_noise_power(1.0, temperature=580.0) == pytest.approx(2 * p, rel=1e-12)
    with pytest.raises(ValueError):
        nf.thermal_noise_power(0.0)


def test_flat_interface_radar_equation_image_source_and_fresnel():
    lam, h, pt, g = 0.15, 1.5, 1e-3, 10 ** 0.5
    # a perfect mirror (Gamma -> -1 as eps_r -> inf) is the free-space Friis link over the image distance 2 h
    friis = pt * g * g * (lam / (4 * math.pi * 2 * h)) ** 2
    assert nf.flat_interface_echo_power(pt, g, g, lam, h, 1e12) == pytest.approx(friis, rel=1e-5)
    # soil eps_r 4: |Gamma| = 1/3, -9.54 dB below the mirror
    p4 = nf.flat_interface_echo_power(pt, g, g, lam, h, 4.0)
    assert 10 * math.log10(p4 / friis) == pytest.approx(20 * math.log10(1 / 3), abs=1e-4)
    assert nf.nadir_reflection(4.0) == pytest.approx(-1 / 3, abs=1e-12)
    # image-source spreading 1/(2h)^2: doubling the height costs 6.02 dB
    ratio = nf.flat_interface_echo_power(pt, g, g, lam, 2 * h, 4.0) / p4
    assert 10 * math.log10(ratio) == pytest.approx(-6.0206, abs=1e-4)
    with pytest.raises(ValueError):
        nf.flat_interface_echo_power(pt, g, g, lam, 0.0, 4.0)


def test_mseq_power_density_integrates_to_one():
    clock = 13.312e9
    f = np.linspace(0, 400 * clock, 2_000_001)
    total = np.sum(nf.mseq_power_density(f, clock)) * (f[1] - f[0])
    assert total == pytest.approx(1.0, abs=2e-3)  # sinc^2 tail beyond 400 f_clk is < 1e-3


def test_averages_fill_the_step_and_noise_falls_10_log10_n():
    a = averaging(RADAR_EQ)
    step = array_preset("array-3x4").step_duration  # 280 ms / 6 steps
    t_hw = 48 * 511 * 512 / 13.312e9  # one hardware-averaged response [s]
    assert a.sw_averages == math.floor(step / t_hw) and a.n_periods == 48 * a.sw_averages
    assert a.scan_time <= step and a.observation_time == pytest.approx(a.n_periods * 511 / 13.312e9)
    one = dataclasses.replace(RADAR_EQ, hw_averages=1)  # 19.7 us per response: up to 2376 fit a step
    base = nf.radar_equation_noise_rms(dataclasses.replace(one, sw_averages=10))
    for n in (20, 40, 160, 2000):
        rms = nf.radar_equation_noise_rms(dataclasses.replace(one, sw_averages=n))
        assert 20 * math.log10(base / rms) == pytest.approx(10 * math.log10(n / 10), abs=1e-9)
    # a longer step (slower switching) averages more; a half duty averages about half as much
    half = averaging(dataclasses.replace(RADAR_EQ, averaging_duty=0.5))
    assert half.sw_averages == math.floor(0.5 * step / t_hw)
    with pytest.raises(ValueError, match="longer than"):
        averaging(dataclasses.replace(RADAR_EQ, hw_averages=100000))
    with pytest.raises(ValueError, match="at most 49"):
        averaging(dataclasses.replace(RADAR_EQ, sw_averages=50))


def test_transmit_power_gain_and_noise_figure_move_the_floor_db_for_db():
    snr = nf.surface_peak_snr_db(RADAR_EQ, 1.5, 4.0)
    assert nf.surface_peak_snr_db(dataclasses.replace(RADAR_EQ, tx_power_dbm=10.0), 1.5, 4.0) \
        == pytest.approx(snr + 10, abs=1e-9)
    assert nf.surface_peak_snr_db(dataclasses.replace(RADAR_EQ, noise_figure_db=13.0), 1.5, 4.0) \
        == pytest.approx(snr - 3, abs=1e-9)
    assert nf.surface_peak_snr_db(dataclasses.replace(RADAR_EQ, antenna_gain_dbi=8.0), 1.5, 4.0) \
        == pytest.approx(snr + 6, abs=1e-9)  # G_t G_r: 3 dB each
    assert nf.surface_peak_snr_db(RADAR_EQ, 3.0, 4.0) == pytest.approx(snr - 6.0206, abs=1e-4)


def test_band_integrals_match_the_flat_band_matched_filter_in_a_narrow_band():
    # over a 1 % band lambda and p(f) are constant: the integrals reduce to 2 P_r p B_eff T / N0
    r = dataclasses.replace(RADAR_EQ, f_min=1.99e9, f_max=2.01e9)
    bw = r.f_max - r.f_min
    b_eff = bw * (1 - BAND_TAPER / 2) ** 2 / (1 - 5 * BAND_TAPER / 8)  # Tukey (int W)^2 / int W^2
    f = np.linspace(r.f_min, r.f_max, 200001)
    W = np.abs(pulse_spectrum(r, f))
    assert np.sum(W) ** 2 / np.sum(W**2) * (f[1] - f[0]) == pytest.approx(b_eff, rel=1e-3)
    g = 10 ** (r.antenna_gain_dbi / 10)
    fc = 0.5 * (r.f_min + r.f_max)
    p_r = nf.flat_interface_echo_power(1e-3 * 10 ** (r.tx_power_dbm / 10), g, g, C0 / fc, 1.5, 4.0)
    t_obs = averaging(r).observation_time
    n0 = nf.thermal_noise_power(1.0, r.noise_figure_db)
    expect = nf.flat_band_peak_snr(p_r, float(nf.mseq_power_density(fc, r.mseq_clock)), t_obs, b_eff, n0)
    assert nf.surface_peak_snr_db(r, 1.5, 4.0) == pytest.approx(10 * math.log10(expect), abs=1e-3)


def test_synthesised_noise_gives_the_predicted_surface_snr():
    # transmit power lowered so that the noise is measurable next to the echo (SNR ~ 25 dB)
    r = dataclasses.replace(RADAR_EQ, tx_power_dbm=-48.0)
    sc = Scene(layers=(SoilLayer(eps_r=4.0, sigma=0.0),))
    x = np.linspace(0.0, 2.0, 96)
    tx = np.column_stack([x, np.zeros_like(x), np.full_like(x, 1.5)])
    clean = synthesize(sc, dataclasses.replace(r, noise="snr", snr_db=float("inf")), None, tx, tx.copy())
    noisy = synthesize(sc, r, None, tx, tx.copy(), seed=3)
    measured = np.std(noisy.samples.astype(np.float64) - clean.samples)
    assert noisy.info["noise_rms"] == pytest.approx(nf.radar_equation_noise_rms(r), rel=1e-12)
    assert measured == pytest.approx(nf.radar_equation_noise_rms(r), rel=0.05)
    peak = np.max(np.abs(clean.samples[0]))
    snr_measured = 20 * math.log10(peak / measured)
    assert snr_measured == pytest.approx(nf.surface_peak_snr_db(r, 1.5, 4.0), abs=0.5)


def test_default_noise_still_follows_snr_db():
    sc = Scene(layers=(SoilLayer(eps_r=4.0, sigma=0.0),))
    tx = np.array([[0.0, 0.0, 1.5]])
    res = synthesize(sc, RadarConfig(coupling=False, snr_db=20.0), None, tx, tx.copy())
    assert res.info["noise_rms"] == pytest.approx((1 / 3) / 3.0 / 10.0, rel=1e-12)


def test_ricker_waveform_is_refused():
    with pytest.raises(ValueError, match="band"):
        nf.radar_equation_noise_rms(dataclasses.replace(RADAR_EQ, waveform="ricker"))


def test_scenario_file_selects_the_noise_model_validated_on_load(tmp_path):
    path = Path(__file__).resolve().parents[1] / "scenarios" / "landmines.toml"
    assert load_scenario(path).radar.noise == "radar-equation"  # the shipped files since 2026-12-19
    assert load_scenario(path, {"radar.noise": "snr"}).radar.noise == "snr"
    s = load_scenario(path, {"radar.noise": "radar-equation", "radar.mseq_clock": 13.312e9})
    assert s.radar.noise == "radar-equation" and averaging(s.radar).sw_averages == 49
    copy = tmp_path / "copy.toml"
    copy.write_text(scenario_to_toml(s))
    assert load_scenario(copy).radar == s.radar  # round trip with every new key explicit
    bad = [({"radar.noise": "thermal"}, "radar.noise"),
           ({"radar.noise": "radar-equation", "radar.mseq_clock": 13.312e9, "radar.sw_averages": 50},
            "radar.sw_averages"),
           ({"radar.noise": "radar-equation", "radar.waveform": "ricker"}, "radar.noise"),
           ({"radar.noise_figure_db": -3.0}, "radar.noise_figure_db")]
    for override, key in bad:
        with pytest.raises(ConfigError) as exc:
            load_scenario(path, override)
        assert key in [p.path for p in exc.value.problems], (override, exc.value.problems)


def test_nadir_surface_echo_is_the_image_source_amplitude():
    """|Gamma_0| / (2 h): eps_r 4 gives Gamma -1/3, so 1/9 per metre at 1.5 m; a height <= 0 is refused."""
    assert nf.nadir_surface_echo(4.0, 1.5) == pytest.approx(1.0 / 9.0, rel=1e-12)
    assert nf.nadir_surface_echo(9.0, 0.25) == pytest.approx(0.5 / 0.5, rel=1e-12)
    with pytest.raises(ValueError, match="height must be > 0"):
        nf.nadir_surface_echo(4.0, 0.0)
