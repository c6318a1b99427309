"""Top-level synthesis of A-scans along the TRUE antenna positions (what the caller passes), deterministic per seed.

trace(t) = surface echo + layer-interface echoes + target and clutter echoes + direct coupling + noise, with
t relative to the trigger (sample k at radar.t0 + k radar.dt). Components and where each is computed:
- Surface, smooth (rms 0) flat or sloped terrain: the specular echo of the plane (image theory at the specular
  point: exact delay, co-polar Fresnel coefficient at the specular angle, pattern in the two ray directions,
  spreading |TX' - RX|), added exactly in the frequency domain.
- Surface, rough or curved (bumps, ruts): the physical-optics (Kirchhoff) sum over the facets of the surface
  grid within the footprint (kernels.py); it gives the coherent echo (reduced by roughness) and the diffuse
  surface clutter together. Facets are grid cells of side min(lambda_min/3, correlation_length/2) in air:
  adjacent-facet delay steps 2 dx sin(theta)/c stay below 1/(2 f_max) up to the 45 deg beam cut-off, so the
  facet sum has no grating artefacts in band (lambda/3 rather than lambda/4 for speed; the fine-grid
  deposit keeps delays exact); the pattern's smooth cut-off avoids truncation artefacts. For a flat surface
  this sum agrees with the image-theory echo to ~1-2 % (the pattern varies over the first Fresnel zone).
- Soil layers: echo of every interface below the first (layered_media.py), with exact per-frequency complex
  propagation (loss and dispersion) in each layer crossed; horizontal layering below the terrain height of the
  surface specular point (an approximation for sloped terrain). Multiples are neglected.
- Targets (targets.py) and clutter (clutter.py): refracted TX and RX legs solved separately (refraction.py)
  through a horizontal interface at the terrain height above each scatterer (the micro-relief is ignored for
  transmission), phase velocity c/n for the ray geometry. Attenuation: exp(-sum alpha_i(f_c) l_i) with alpha at
  the band centre f_c from the exact propagation constant; when the loss tangent at f_min exceeds
  `DISPERSIVE_LOSS_TANGENT`, echoes are also split into bins of their equivalent lossy path length l (loss
  exponent / alpha of the dominant lossy layer) and each bin gets the exact per-frequency residual
  exp(-l [gamma(f) - j 2 pi f n / c - alpha(f_c)]) of that layer (exact for one lossy layer; for several lossy
  layers their dispersion is approximated by the dominant layer's). Work is restricted to the antenna
  footprint by a grid hash.
- Lying metal cylinders (targets.py, `pec_cyl_radius` > 0): their facets are summed apart (one group per
  target), twice: with the full PO response (S_all) and with the share cos^2(psi) of the polarisation along the
  axis (S_TM, rho = 0). The group's echo is r_TE S_all + (r_TM - r_TE) S_TM per frequency, with r = T / T_PO
  the exact/PO backscatter ratio of an infinite PEC cylinder of that radius at ka = 2 pi f n_host a / c
  (cylinder_series.py), i.e. TM on the share along the axis and TE on the rest: creeping waves and the
  resonance region of the cross-section are exact, finite-length effects stay PO.
- Coupling (radar.coupling): an early pulse at delay |TX - RX| / c, amplitude coupling_db relative to the
  median surface echo, followed by a ringing tail of `RING_N` alternating copies spaced 1/(2 f_c) decaying
  by `RING_DECAY` each.
- Noise (snr_db finite): white Gaussian noise (band-limited to [f_min, f_max] for "band"/"msequence"), rms =
  median surface echo amplitude / 10^(snr_db/20), seeded per chunk of `CHUNK` scans.
- M-sequence mode: raw samples = the noise-free impulse response evaluated exactly (band-limited) on the raw
  grid t0 + j / mseq_clock over one code period (zero outside the trace window), circularly convolved with the
  code, plus white noise of rms noise_rms (L + 1)/sqrt(L) (so that after correlation it matches `samples`).
Antenna pattern: antenna.py (body frame from q_body_to_enu, identity when None). Fresnel coefficients use the
real index sqrt(eps_r) also in conducting soils (the loss enters through the propagation constant only).
Units: with a unit-peak pulse, an echo's amplitude is reflection coefficient x pattern x transmission / spreading
[1/m] (e.g. the surface echo of a half-space at height h is (1 - n)/(1 + n)/(2 h) at t = 2 h / c).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import scipy.fft

from gprsar.forward.antenna import VivaldiPattern
from gprsar.forward.kernels import subsurface_kernel, surface_facets_kernel
from gprsar.forward.synthesis_setup import HASH_CELL, SynthesisSetup, setup_synthesis
from gprsar.forward.waveforms import mseq_modulate, tukey_band
from gprsar.radar.array_presets import ArrayGeometry
from gprsar.radar.config import RadarConfig
from gprsar.scene import Scene

logger = logging.getLogger(__name__)

CHUNK = 1024  # scans per chunk (divided by the loss bins); noise is seeded per chunk: independent of threads


@dataclass
class SynthesisResult:
    """Synthesised A-scans: time axis, impulse responses and (M-sequence mode) raw samples."""

    t: np.ndarray  # [Ns] sample times relative to the trigger [s]
    samples: np.ndarray  # float32 [N, Ns] impulse responses
    raw_samples: np.ndarray | None = None  # float32 [N, Nr] raw M-sequence samples
    raw_dt: float | None = None  # raw sample interval [s]
    mseq_code: np.ndarray | None = None  # int8 [Nr] transmitted +-1 sequence
    info: dict = field(default_factory=dict)  # counts, noise rms, timings


@dataclass
class ChunkBuffers:
    """Fine-grid scratch series reused by every chunk: sp (pulse-convolved), sd (derivative-convolved)."""

    chunk: int  # scans per chunk
    sp: np.ndarray  # [min(chunk, N), n_bins, n_fine]
    sd: np.ndarray

    @classmethod
    def for_setup(cls, setup: SynthesisSetup) -> "ChunkBuffers":
        """Buffers for `setup`, chunk size CHUNK divided by its loss bins (at least 64 scans)."""
        chunk = max(64, CHUNK // setup.loss.n_bins)
        shape = (min(chunk, setup.n_scans), setup.loss.n_bins, setup.grid.n_fine)
        return cls(chunk, np.zeros(shape), np.zeros(shape))

    def n_chunks(self, n_scans: int) -> int:
        """Number of chunks covering n_scans scans."""
        return (n_scans + self.chunk - 1) // self.chunk

    def bounds(self, c: int, n_scans: int) -> tuple[int, int]:
        """Scan range [a, b) of chunk c."""
        return c * self.chunk, min(n_scans, (c + 1) * self.chunk)


@dataclass
class SynthesisChunk:
    """One chunk of synthesised scans [a, b) and the time its kernels took."""

    a: int
    b: int
    samples: np.ndarray  # float64 [n, Ns] impulse responses
    raw: np.ndarray | None  # float64 [n, L] raw M-sequence samples
    kernel_s: float  # time in the surface and subsurface kernels [s]
    surface_kernel_s: float  # of which the surface-facet kernel [s]


def synthesize(scene: Scene, radar: RadarConfig, geometry: ArrayGeometry | None, tx_pos_enu: np.ndarray,
               rx_pos_enu: np.ndarray, channel: np.ndarray | None = None, q_body_to_enu: np.ndarray | None = None,
               seed: int = 0, area: tuple | None = None, progress: Callable[[int, int], None] | None = None,
               pattern: VivaldiPattern | None = None, surface_ref: float | None = None,
               noise_stream: int = 0) -> SynthesisResult:
    """Synthesise A-scans [N, Ns] (impulse responses, 1/m units of the transmitted pulse) at the given antennas.

    tx_pos_enu, rx_pos_enu: true phase centres [N, 3] (local ENU, m); channel [N] (checked against geometry);
    q_body_to_enu [N, 4] (w, x, y, z) orients the beams (None = level, body axes = ENU axes); area
    (x_min, x_max, y_min, y_max) [m] where clutter and the rough surface are realised (extended to cover every
    footprint; None = the footprints); progress(done, total) is called after each chunk of scans.
    A radar synthesised piece by piece (hil.twin's virtual radar: one switching cycle per call) passes the same
    seed and area every time (one realisation of the rough surface and clutter), the flight's surface_ref
    [1/m] (the nadir surface echo the noise and coupling levels are relative to; None = the median of these
    scans) and a new noise_stream per call (independent noise; 0 = the default stream).
    """
    t_begin = time.perf_counter()
    setup = setup_synthesis(scene, radar, geometry, tx_pos_enu, rx_pos_enu, channel, q_body_to_enu, seed, area,
                            pattern, surface_ref, noise_stream)
    N, Ns = setup.n_scans, setup.grid.n_samples
    out = np.empty((N, Ns), np.float32)
    raw = np.empty((N, setup.mseq.code.size), np.float32) if setup.mseq is not None else None
    buf = ChunkBuffers.for_setup(setup)
    t_kernel = t_surface = 0.0
    n_chunks = buf.n_chunks(N)
    for c in range(n_chunks):
        ch = synthesize_chunk(setup, c, buf)
        out[ch.a:ch.b] = ch.samples
        if raw is not None:
            raw[ch.a:ch.b] = ch.raw
        t_kernel += ch.kernel_s
        t_surface += ch.surface_kernel_s
        logger.debug("synthesised chunk %d/%d (scans %d-%d of %d)", c + 1, n_chunks, ch.a, ch.b, N)
        if progress is not None:
            progress(ch.b, N)
    info = _info(setup, t_kernel, t_surface, time.perf_counter() - t_begin)
    logger.info("synthesised %d scans in %.2f s (kernels %.2f s)", N, info["total_s"], t_kernel)
    t = radar.t0 + radar.dt * np.arange(Ns)
    if setup.mseq is not None:
        return SynthesisResult(t, out, raw, setup.mseq.raw_dt, setup.mseq.code, info)
    return SynthesisResult(t, out, info=info)


def _info(setup: SynthesisSetup, t_kernel: float, t_surface: float, total_s: float) -> dict:
    """SynthesisResult.info: counts, noise rms [1/m], surface reference [1/m], timings [s], fine dt [s], area [m]."""
    sub = setup.sub
    grid = setup.surface.grid
    return dict(n_scans=setup.n_scans, n_items=sub.n_items, n_points=sub.n_points,
                n_facets=sub.n_items - sub.n_points, n_cylinder_series_groups=len(sub.cylinders),
                n_surface_cells=0 if grid is None else int(grid.z.size), loss_bins=setup.loss.n_bins,
                noise_rms=setup.noise_rms, surface_ref=setup.surface.a_ref, kernel_s=t_kernel,
                surface_kernel_s=t_surface, total_s=total_s, fine_dt=setup.grid.dt_fine, area=setup.area)


def synthesize_chunk(setup: SynthesisSetup, c: int, buf: ChunkBuffers) -> SynthesisChunk:
    """Synthesise chunk c of `buf` (scans [a, b)) from `setup`: impulse responses [1/m] and raw M-sequence."""
    a, b = buf.bounds(c, setup.n_scans)
    t_kernel, t_surface = _run_kernels(setup, a, b, buf)
    Yb, t_cyl = _scatterer_spectrum(setup, a, b, buf)
    _add_closed_form_echoes(setup, a, b, Yb)
    Yb *= setup.grid.pulse_band
    y = _impulse_responses(setup, Yb, c)
    rr = _mseq_raw(setup, Yb, c) if setup.mseq is not None else None
    return SynthesisChunk(a, b, y, rr, t_kernel + t_cyl, t_surface)


def _run_kernels(setup: SynthesisSetup, a: int, b: int, buf: ChunkBuffers) -> tuple[float, float]:
    """Zero the chunk's fine series and deposit the surface facets and buried scatterers; (kernel, surface) [s]."""
    n = b - a
    ant, g, sub, surf = setup.ant, setup.grid, setup.sub, setup.surface
    sp, sd = buf.sp[:n], buf.sd[:n]
    sp[:] = 0.0
    sd[:] = 0.0
    t1 = time.perf_counter()
    if surf.grid is not None:
        grid = surf.grid
        surface_facets_kernel(ant.tx_pos_enu[a:b], ant.rx_pos_enu[a:b], ant.rot_body_to_enu[a:b], ant.r_tx[a:b],
                              ant.r_rx[a:b], grid.x0, grid.y0, grid.dx, grid.z, grid.gx, grid.gy, surf.inv_norm,
                              surf.gamma_table, *setup.pattern_tables, sd[:, 0], g.t_start, g.dt_fine)
    t2 = time.perf_counter()
    if sub.items.size:
        _run_subsurface(setup, (sub.items, sub.hash), a, b, sp, sd)
    return time.perf_counter() - t1, t2 - t1


def _scatterer_spectrum(setup: SynthesisSetup, a: int, b: int, buf: ChunkBuffers) -> tuple[np.ndarray, float]:
    """Band spectrum [n, M] of the kernel-summed echoes (cylinder groups corrected), deposit undone; time [s]."""
    n = b - a
    if not setup.has_scatterers:
        return np.zeros((n, setup.grid.f_band.size), complex), 0.0
    g, loss = setup.grid, setup.loss
    fb, bins = g.f_band, g.band_bins
    Sp = scipy.fft.rfft(buf.sp[:n], axis=2, workers=-1)[:, :, bins]
    Sd = scipy.fft.rfft(buf.sd[:n], axis=2, workers=-1)[:, :, bins]
    S = Sp + 2j * np.pi * fb * Sd
    t_kernel = 0.0
    for grp in setup.sub.cylinders:
        ant, sub = setup.ant, setup.sub
        if not grp.near(ant.tx_pos_enu[a:b], ant.rx_pos_enu[a:b], sub.rs_tx[a:b], sub.rs_rx[a:b]):
            continue
        resp = []
        for part in (grp.full, grp.tm):
            t1 = time.perf_counter()
            buf.sd[:n] = 0.0
            _run_subsurface(setup, part, a, b, buf.sp[:n], buf.sd[:n])
            t_kernel += time.perf_counter() - t1
            resp.append(2j * np.pi * fb * scipy.fft.rfft(buf.sd[:n], axis=2, workers=-1)[:, :, bins])
        S += grp.r_te * resp[0] + (grp.r_tm - grp.r_te) * resp[1]
    Yb = (S[:, 0] if loss.resid is None else np.einsum("nbm,bm->nm", S, loss.bin_factor)) / g.deposit_tf_band
    return Yb, t_kernel


def _add_closed_form_echoes(setup: SynthesisSetup, a: int, b: int, Yb: np.ndarray) -> None:
    """Add the image-theory surface echo (smooth surface), interface echoes and coupling to Yb [n, M]."""
    fb, t_start = setup.grid.f_band, setup.grid.t_start
    surf, itf, coup = setup.surface, setup.interfaces, setup.coupling
    if surf.grid is None:
        Yb += surf.amp_img[a:b, None] * np.exp(-2j * np.pi * fb * (surf.tau_img[a:b, None] - t_start))
    if itf is not None:
        ph = itf.tau[a:b, :, None] - t_start  # [n, K, 1]
        loss = np.einsum("nkl,lm->nkm", itf.ell[a:b], itf.gamma_resid)
        Yb += np.sum(itf.amp[a:b, :, None] * np.exp(-2j * np.pi * fb * ph - loss), axis=1)
    if coup.amp:
        Yb += coup.amp * np.exp(-2j * np.pi * fb * (coup.tau[a:b, None] - t_start)) * coup.ring


def _impulse_responses(setup: SynthesisSetup, Yb: np.ndarray, c: int) -> np.ndarray:
    """Traces [n, Ns] from the band spectrum Yb (pulse applied), plus chunk c's seeded white noise."""
    g = setup.grid
    n = Yb.shape[0]
    Y = np.zeros((n, g.n_freq), complex)
    Y[:, g.band_bins] = Yb
    y = scipy.fft.irfft(Y, n=g.n_coarse, axis=1, workers=-1)[:, g.pad:g.pad + g.n_samples] / g.dt
    if setup.noise_rms > 0:
        rng = np.random.default_rng(np.random.SeedSequence(_noise_key(setup, 31, c)))
        y += _noise(rng, n, g.n_samples, g.dt, setup.radar, setup.noise_rms)
    return y


def _noise_key(setup: SynthesisSetup, kind: int, c: int) -> list[int]:
    """Entropy of chunk c's noise of one kind (31 traces, 37 raw samples) in the setup's noise stream."""
    key = [int(setup.seed), kind, c]
    return key + [int(setup.noise_stream)] if setup.noise_stream else key


def _mseq_raw(setup: SynthesisSetup, Yb: np.ndarray, c: int) -> np.ndarray:
    """Raw M-sequence samples [n, L]: the exact band-limited response on the raw grid convolved with the code."""
    g, ms = setup.grid, setup.mseq
    L = ms.code.size
    hr = np.zeros((Yb.shape[0], L))
    hr[:, ms.in_window] = 2.0 * np.real(Yb @ ms.dft) / (g.n_coarse * g.dt) / g.dt
    rr = mseq_modulate(hr, ms.code)
    if setup.noise_rms > 0:
        rng = np.random.default_rng(np.random.SeedSequence(_noise_key(setup, 37, c)))
        rr += rng.standard_normal(rr.shape) * setup.noise_rms * (L + 1) / math.sqrt(L)
    return rr


def _run_subsurface(setup: SynthesisSetup, part: tuple, a: int, b: int, sp: np.ndarray, sd: np.ndarray) -> None:
    """Accumulate the echoes of one (ScattererSet, grid hash) pair for scans [a, b) into sp, sd (subsurface_kernel)."""
    it, (cs, ci, hx0, hy0, hnx, hny) = part
    ant, soil, sub, loss, g = setup.ant, setup.soil, setup.sub, setup.loss, setup.grid
    subsurface_kernel(ant.tx_pos_enu[a:b], ant.rx_pos_enu[a:b], ant.rot_body_to_enu[a:b], sub.rs_tx[a:b],
                      sub.rs_rx[a:b], it.x, it.y, it.z, it.z_if, it.gx, it.gy, it.area, it.amp,
                      it.extra_tau, it.extra_loss, it.kind, it.axis_x, it.axis_y, it.rho, it.spec_radius,
                      cs, ci, hx0, hy0, HASH_CELL, hnx, hny, soil.n, soil.top, soil.bottom, soil.alpha,
                      *setup.pattern_tables, sp, sd, g.t_start, g.dt_fine, loss.alpha_dom, loss.dl)


def _noise(rng: np.random.Generator, n: int, Ns: int, dt: float, radar: RadarConfig, rms: float) -> np.ndarray:
    w = rng.standard_normal((n, Ns))
    if radar.waveform == "ricker":
        return w * rms
    f = scipy.fft.rfftfreq(Ns, dt)
    win = tukey_band(f, radar.f_min, radar.f_max)
    y = scipy.fft.irfft(scipy.fft.rfft(w, axis=1) * win, n=Ns, axis=1)
    scale = math.sqrt(np.mean(win[1:] ** 2) * (Ns // 2) * 2 / Ns) if win.any() else 1.0
    return y * (rms / max(scale, 1e-30))
