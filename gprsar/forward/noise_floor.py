"""Thermal-noise floor of an M-sequence UWB radar from the radar equation (SI units; radar.noise = "radar-equation").

The forward model's traces are impulse responses in units of the transmitted pulse: a flat soil at height h
echoes Gamma / (2 h) [1/m] (synthesize.py). This module turns the radar's documented hardware figures into the
rms of the white noise on those traces, in the same [1/m] units, so that the noise no longer follows a fixed
surface-echo-to-noise ratio but the physics of the receiver:

- Receiver noise: one-sided power spectral density N0 = k T0 F [W/Hz] (T0 = 290 K, F the noise factor).
- Excitation: a +-1 maximum-length sequence of L = 2^order - 1 chips at the clock f_clk, power P_t; its
  one-sided power spectral density is P_t p(f), p(f) = (2 / f_clk) sinc^2(f / f_clk) (integral 1).
- Averaging (gprsar/radar/averaging.py): each A-scan is the coherent average of N sequence periods, an
  equivalent observation time T = N L / f_clk. The subsampling receiver takes one sample per chip position
  and period; its noise is counted over the equivalent-time Nyquist band f_clk / 2 (an assumption: a
  sampler whose analogue input band is wider aliases proportionally more noise into the trace).
- Estimate of the transfer function: the error of H(f) = R(f) / X(f) has two-sided spectral density
  N0 / (P_t p(f) T); the processed impulse response is the band-limited pulse P(f) (p(0) = 1) applied to it,
  so its noise variance is  var = (2 / T) integral_0^inf |P(f)|^2 N0 / (P_t p(f)) df.
- Signal: the radar equation of a flat interface by image theory, P_r = P_t G_t G_r lambda^2 |Gamma|^2 /
  ((4 pi)^2 (2 h)^2) (a free-space link of length 2 h times |Gamma|^2); as an amplitude transfer sqrt(G_t G_r)
  lambda / (4 pi) |Gamma| / (2 h), and after the band-limited pulse the peak is (Gamma / (2 h)) K with
  K = 2 integral_0^inf P(f) sqrt(G_t G_r) lambda(f) / (4 pi) df [m] (antenna gain frequency-independent).
- The noise rms in trace units is then sqrt(var) / K [1/m], independent of the geometry; the surface echo's
  peak signal-to-noise ratio at height h is (|Gamma| / (2 h))^2 / rms^2. For a flat band (p, lambda constant
  over it) this is the matched-filter result 2 P_r p B_eff T / N0, B_eff = (int P)^2 / int P^2 the pulse's
  equivalent band (`flat_band_peak_snr`; the tests check the two against each other).
The model's noise keeps the pulse's spectral shape (band-limited white noise, synthesize.py), i.e. the small
variation of p(f) over the processing band is neglected in the shape but not in the level.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from gprsar.forward.layered_media import fresnel_reflection
from gprsar.forward.waveforms import pulse_max_frequency, pulse_spectrum
from gprsar.radar.array_presets import ArrayGeometry
from gprsar.radar.averaging import averaging
from gprsar.radar.config import RadarConfig
from gprsar.scene import C0

logger = logging.getLogger(__name__)

BOLTZMANN = 1.380649e-23  # [J/K] (exact, SI 2019)
T0 = 290.0  # reference temperature of the noise figure [K] (IEEE)
N_FREQ = 4096  # frequency points of the band integrals [-]


def thermal_noise_power(bandwidth: float, noise_figure_db: float = 0.0, temperature: float = T0) -> float:
    """Noise power k T B F [W] in a bandwidth [Hz] of a receiver with noise figure [dB] at temperature [K]."""
    if not (bandwidth > 0 and temperature > 0):
        raise ValueError(f"need bandwidth > 0 Hz and temperature > 0 K, got {bandwidth}, {temperature}")
    return BOLTZMANN * temperature * bandwidth * 10 ** (noise_figure_db / 10.0)


def flat_interface_echo_power(tx_power: float, gain_tx: float, gain_rx: float, wavelength: float, height: float,
                              eps_r: float) -> float:
    """Received power [W] of the nadir echo of a flat half-space eps_r at height [m] (image-source radar equation).

    P_r = P_t G_t G_r lambda^2 |Gamma|^2 / ((4 pi)^2 (2 h)^2), Gamma = (1 - n) / (1 + n): tx_power [W], gains
    [-] (linear), wavelength [m].
    """
    if not (tx_power >= 0 and gain_tx > 0 and gain_rx > 0 and wavelength > 0 and height > 0 and eps_r >= 1):
        raise ValueError("need tx_power >= 0 W, gains > 0, wavelength > 0 m, height > 0 m and eps_r >= 1")
    gamma = nadir_reflection(eps_r)
    return tx_power * gain_tx * gain_rx * wavelength**2 * gamma**2 / ((4 * math.pi) ** 2 * (2 * height) ** 2)


def nadir_reflection(eps_r: float) -> float:
    """Fresnel reflection coefficient [-] of air over a half-space eps_r at normal incidence, (1 - n) / (1 + n)."""
    return float(np.real(fresnel_reflection(1.0, math.sqrt(eps_r), 1.0)[0]))


def mseq_power_density(f: np.ndarray, clock: float) -> np.ndarray:
    """One-sided power spectral density per watt p(f) [1/Hz] of a +-1 M-sequence at chip rate clock [Hz]."""
    return (2.0 / clock) * np.sinc(np.asarray(f, dtype=np.float64) / clock) ** 2


def _band(radar: RadarConfig) -> tuple[np.ndarray, np.ndarray, float]:
    """Frequencies [Hz] over the pulse's band, |P(f)| [1/Hz] there, and the grid step [Hz]."""
    if radar.waveform not in ("band", "msequence"):
        raise ValueError(f"radar.noise = \"radar-equation\" needs waveform \"band\" or \"msequence\" (the noise "
                         f"is band-limited like the pulse), got {radar.waveform!r}")
    f = np.linspace(radar.f_min, pulse_max_frequency(radar), N_FREQ)
    return f, np.abs(pulse_spectrum(radar, f)), float(f[1] - f[0])


def pulse_transfer(radar: RadarConfig) -> float:
    """K [m]: peak of the processed nadir echo per unit Gamma / (2 h), 2 int P(f) G lambda(f) / (4 pi) df."""
    f, P, df = _band(radar)
    gain = 10 ** (radar.antenna_gain_dbi / 10.0)  # G_t = G_r (identical elements)
    return float(2.0 * np.sum(P * gain * (C0 / f) / (4 * math.pi)) * df)


def impulse_response_noise_variance(radar: RadarConfig, geometry: ArrayGeometry | None = None) -> float:
    """Noise variance [-] of the processed impulse response (V/V), (2/T) int |P|^2 N0 / (P_t p(f)) df."""
    f, P, df = _band(radar)
    n0 = thermal_noise_power(1.0, radar.noise_figure_db)  # [W/Hz]
    p_t = 1e-3 * 10 ** (radar.tx_power_dbm / 10.0)  # [W]
    T = averaging(radar, geometry).observation_time
    return float(2.0 / T * np.sum(P**2 * n0 / (p_t * mseq_power_density(f, radar.mseq_clock))) * df)


def radar_equation_noise_rms(radar: RadarConfig, geometry: ArrayGeometry | None = None) -> float:
    """White-noise rms [1/m] of the traces (units of the transmitted pulse) from the radar's hardware figures."""
    rms = math.sqrt(impulse_response_noise_variance(radar, geometry)) / pulse_transfer(radar)
    logger.info("radar-equation noise: %d periods averaged per A-scan, rms %.3g 1/m", averaging(radar, geometry)
                .n_periods, rms)
    return rms


def surface_peak_snr_db(radar: RadarConfig, height: float, eps_r: float,
                        geometry: ArrayGeometry | None = None) -> float:
    """Peak nadir surface echo to rms noise [dB] at antenna height [m] over a flat half-space eps_r."""
    return 20 * math.log10(nadir_surface_echo(eps_r, height) / radar_equation_noise_rms(radar, geometry))


def nadir_surface_echo(eps_r: float, height: float) -> float:
    """Amplitude [1/m] of the nadir echo of a flat half-space eps_r at antenna height [m]: |Gamma_0| / (2 h)
    (the noise and coupling reference of a flight at its planned height)."""
    if not height > 0:
        raise ValueError(f"height must be > 0 m, got {height}")
    return abs(nadir_reflection(eps_r)) / (2.0 * height)


def flat_band_peak_snr(echo_power: float, power_density: float, observation_time: float, band_efficiency: float,
                       n0: float) -> float:
    """Matched-filter peak SNR [-] 2 P_r p B_eff T / N0 when P_r [W] (at band centre), the excitation's density
    p [1/Hz], the observation time T [s] and the noise density N0 [W/Hz] are constant over a band of
    equivalent width B_eff = (int P)^2 / int P^2 [Hz] (band_efficiency)."""
    return 2.0 * echo_power * power_density * band_efficiency * observation_time / n0
