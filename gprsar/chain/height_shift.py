"""Height shift (seed 000 Sec. 3.1.1, eq. 1-2): move every trace to the common height h_ref and trim.

A trace recorded at antenna height h (common mid-point height above z = 0) is advanced by the two-way time
tau = 2 (sqrt(h^2 + a^2) - sqrt(h_ref^2 + a^2)) / c, where a is the horizontal TX-RX half offset (a = 0:
tau = 2 dh / c as in the seed; for a bistatic pair this makes the shift exact for the surface echo). The shift
is a band-limited fractional delay in the frequency domain. All traces are trimmed to the same window: with
|h - h_ref| <= max_dev, output sample k' lies at t0 + (m + k') dt with m = ceil(2 max_dev / (c dt)); scans
further away than max_dev from h_ref are reported invalid (dropped by the pipeline).

Also here: the refraction geometry of eq. 1 (Snell at the air-soil interface) and the range error of the
height shift (seed 000 Fig. 4-5), used by the tests and by the bistatic offset correction. The refraction point
comes from the chain's one solver, `gprsar.chain.refraction_table.refraction_offset`; the critical angle of
eq. 2 is `gprsar.em.critical_angle`. The forward model (`gprsar.forward.refraction`) solves the same geometry
with its own code on purpose: the chain's solver must never be what the synthetic data are checked against.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.fft as sfft

from gprsar.chain.refraction_table import refraction_offset
from gprsar.scene import C0


def refracted_range(h: np.ndarray, d: np.ndarray, dist: np.ndarray, eps_r: float) -> np.ndarray:
    """One-way optical path R_T = R_air + sqrt(eps_r) R_soil [m] from an antenna at height h to depth d."""
    h, d, dist = np.broadcast_arrays(np.asarray(h, float), np.asarray(d, float), np.abs(np.asarray(dist, float)))
    x = refraction_offset(h, d, dist, eps_r)
    return np.hypot(x, h) + math.sqrt(eps_r) * np.hypot(dist - x, d)


def incidence_angle(h: np.ndarray, d: np.ndarray, dist: np.ndarray, eps_r: float) -> np.ndarray:
    """Angle of incidence in air [rad] of the refracted ray from height h to depth d at horizontal distance dist."""
    x = refraction_offset(h, d, dist, eps_r)
    return np.arctan2(x, np.asarray(h, float))


def height_shift_range_error(h_ref: float, dh: np.ndarray, depth: np.ndarray, dist: float, eps_r: float) -> np.ndarray:
    """|R_T(h_ref + dh) - (R_T(h_ref) + dh)| [m]: range error of the height shift (seed 000 Sec. 3.1.1)."""
    dh = np.asarray(dh, float)
    depth = np.asarray(depth, float)
    return np.abs(refracted_range(h_ref + dh, depth, dist, eps_r) - (refracted_range(h_ref, depth, dist, eps_r) + dh))


def shift_margin(max_dev: float, dt: float) -> int:
    """Samples m trimmed at each end of a trace so that shifts up to max_dev [m] of height stay inside it."""
    return int(math.ceil(2.0 * max_dev / (C0 * dt) - 1e-9))


def shift_to_height(samples: np.ndarray, dt: float, t0: float, h: np.ndarray, h_ref: float,
                    half_offset: np.ndarray | float = 0.0, max_dev: float = 0.3,
                    chunk: int = 4096) -> tuple[np.ndarray, float, np.ndarray]:
    """Traces shifted to height h_ref [m] and trimmed: (float32 [N, Ns - 2m], new t0 [s], valid bool [N])."""
    x = np.asarray(samples, dtype=np.float32)
    n, ns = x.shape
    h = np.asarray(h, float)
    a = np.broadcast_to(np.asarray(half_offset, float), (n,))
    if h.shape != (n,):
        raise ValueError(f"h must have shape ({n},), got {h.shape}")
    m = shift_margin(max_dev, dt)
    if ns - 2 * m < 2:
        raise ValueError(f"traces of {ns} samples are too short to trim {m} samples per end (max_dev={max_dev} m)")
    tau = 2.0 * (np.hypot(h, a) - np.hypot(h_ref, a)) / C0
    valid = np.abs(h - h_ref) <= max_dev
    nfft = sfft.next_fast_len(ns + m + 8, real=True)
    f = sfft.rfftfreq(nfft, dt)
    out = np.zeros((n, ns - 2 * m), np.float32)
    for s in range(0, n, chunk):
        e = min(n, s + chunk)
        spec = sfft.rfft(x[s:e], n=nfft, axis=1, workers=-1)
        spec *= np.exp(2j * np.pi * f[None, :] * np.where(valid[s:e], tau[s:e], 0.0)[:, None]).astype(np.complex64)
        out[s:e] = sfft.irfft(spec, n=nfft, axis=1, workers=-1)[:, m:ns - m]
    out[~valid] = 0.0
    return out, t0 + m * dt, valid
