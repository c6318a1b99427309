"""Waveforms (gprsar.forward.waveforms): band pulse, gprMax Ricker, M-sequence modulation/correlation."""

import math

import numpy as np
import pytest

from gprsar.forward.waveforms import (mseq_code, mseq_correlate, mseq_modulate, pulse_spectrum, pulse_time,
                                      ricker_gprmax, tukey_band)
from gprsar.radar.config import RadarConfig


def test_band_pulse_is_zero_phase_with_unit_peak():
    r = RadarConfig(waveform="band")
    t = np.linspace(-2e-9, 2e-9, 401)
    p = pulse_time(r, t)
    assert p[200] == pytest.approx(1.0, abs=1e-3)
    assert np.argmax(p) == 200
    assert np.allclose(p, p[::-1], atol=1e-6)
    f = np.array([0.5e9, 1.0e9, 2.0e9, 3.0e9, 3.5e9])
    assert np.allclose(tukey_band(f, 1e9, 3e9), [0, 0, 1, 0, 0])


def test_ricker_follows_gprmax_convention():
    fc = 1.5e9
    r = RadarConfig(waveform="ricker", ricker_fc=fc)
    t = np.linspace(0, 3e-9, 301)
    w = ricker_gprmax(t, fc)
    assert t[np.argmax(w)] == pytest.approx(math.sqrt(2) / fc, abs=1e-11)
    assert w.max() == pytest.approx(1.0, abs=1e-3)
    assert np.max(np.abs(pulse_time(r, t) - w)) < 1e-4  # spectrum and time form agree


def test_pulse_spectrum_rejects_unknown_waveform():
    with pytest.raises(ValueError, match="waveform"):
        pulse_spectrum(RadarConfig(waveform="chirp"), np.array([1e9]))


def test_mseq_code_and_exact_correlation():
    code = mseq_code(9)
    assert code.dtype == np.int8 and code.size == 511
    assert set(np.unique(code)) == {-1, 1}
    rng = np.random.default_rng(0)
    h = rng.standard_normal((3, 511))
    raw = mseq_modulate(h, code)
    assert np.allclose(mseq_correlate(raw, code), h, atol=1e-10)
    with pytest.raises(ValueError):
        mseq_code(1)
    with pytest.raises(ValueError):
        mseq_correlate(raw[:, :100], code)


@pytest.mark.slow  # gprMax is the fdtd extra, installed by make test-slow
def test_ricker_equals_gprmax_waveform_class():
    import gprMax.waveforms as gprmax_waveforms

    w = gprmax_waveforms.Waveform()
    w.type, w.freq = "ricker", 1.2e9
    w.calculate_coefficients()
    t = np.linspace(0, 3e-9, 61)
    ref = np.array([w.calculate_value(ti, 1e-12) for ti in t])
    assert np.allclose(ricker_gprmax(t, 1.2e9), ref, atol=1e-12)
