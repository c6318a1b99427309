"""Benchmark: `gprsar.chain.masked_sar.masked_sar_image` on a survey the size of seed 000's IED scenario.

Seed 000 Sec. 4.2, Table 4. Image 4.5 m x 12 m on the chain's grid (ChainConfig dxy, z_min..z_max at dz: 91 x
241 columns x 41 slices by default); 25,625 positions in 91 along-track sweeps 0.05 m apart (so 4.3 cm
along-track, the spacing that gives the published count), 1.5 m height with jitter, one TX and two RX (51,250
A-scans of 450 samples at 50 ps, band 0.6-3 GHz), eps_r = 4. The mask is the production default for this
radar: ChainConfig's mask_along and the scenario default mask_across of the seed 000 single-1x2 radar
(scenarios.schema.DEFAULT_MASK_ACROSS: 2 m x 2 m as published). Traces are thermal noise plus a few point
echoes at their exact refracted delays. Published: 88,852 s on an i7-8750H laptop (masked SAR, original
measurements, co-registration).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numba
import numpy as np

from gprsar.chain.masked_sar import _analytic_planes, masked_sar_image, scans_in_mask_count
from gprsar.chain.pipeline import ChainConfig
from gprsar.chain.refraction_table import RefractionTable, one_way_time_exact
from gprsar.stage_timing import StageTiming, peak_rss_mb
from scenarios.schema import DEFAULT_MASK_ACROSS

SEED000_ARRAY = "single-1x2"  # the seed 000 radar (one TX, two RX), whose default mask_across applies


@dataclass(frozen=True)
class SyntheticSurvey:
    """Bistatic A-scans and the geometry they were made for (local ENU, SI)."""

    tx_pos: np.ndarray  # [N, 3] m
    rx_pos: np.ndarray  # [N, 3] m
    traces: np.ndarray  # float32 [N, Ns]
    t0: float  # s
    dt: float  # s
    f_min: float  # Hz
    f_max: float  # Hz
    eps_r: float
    targets: np.ndarray  # [K, 3] point scatterers (x, y, z) m


def synthetic_ied_survey(n_positions: int = 25_625, width: float = 4.5, length: float = 12.0,
                         sweep_spacing: float = 0.05, height: float = 1.5, n_samples: int = 450,
                         dt: float = 50e-12, eps_r: float = 4.0, seed: int = 0) -> SyntheticSurvey:
    """Survey of n_positions positions x 2 channels over width x length [m] with point echoes and noise."""
    rng = np.random.default_rng(seed)
    n_sweeps = int(round(width / sweep_spacing)) + 1
    per_sweep = int(math.ceil(n_positions / n_sweeps))
    xs = np.linspace(0.0, width, n_sweeps)
    ys = np.linspace(0.0, length, per_sweep)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    X, Y = X.ravel()[:n_positions], Y.ravel()[:n_positions]
    X = X + rng.normal(0.0, 0.01, X.size)
    Y = Y + rng.normal(0.0, 0.005, Y.size)
    H = np.clip(height + rng.normal(0.0, 0.04, X.size), height - 0.15, height + 0.15)
    tx = np.column_stack([X, Y, H])
    rx_offsets = (-0.12, 0.12)  # two receivers either side of the transmitter, across-track [m]
    tx_pos = np.concatenate([tx, tx])
    rx_pos = np.concatenate([np.column_stack([X + o, Y, H]) for o in rx_offsets])
    targets = np.array([[1.0, 2.0, -0.10], [2.2, 4.5, -0.20], [3.4, 7.7, -0.07], [1.6, 9.3, -0.30],
                        [3.0, 11.0, -0.15]])
    t = dt * np.arange(n_samples)
    traces = (0.05 * rng.standard_normal((tx_pos.shape[0], n_samples))).astype(np.float32)
    f0, sig = 1.8e9, 0.35e-9  # Gabor pulse, most of its energy inside 0.6-3 GHz
    for p in targets:
        tau = (one_way_time_exact(np.hypot(tx_pos[:, 0] - p[0], tx_pos[:, 1] - p[1]), tx_pos[:, 2], p[2], eps_r)
               + one_way_time_exact(np.hypot(rx_pos[:, 0] - p[0], rx_pos[:, 1] - p[1]), rx_pos[:, 2], p[2],
                                    eps_r))
        for s0 in range(0, tau.size, 8192):
            dtau = t[None, :] - tau[s0:s0 + 8192, None]
            traces[s0:s0 + 8192] += (np.cos(2 * np.pi * f0 * dtau) * np.exp(-0.5 * (dtau / sig) ** 2)).astype(
                np.float32)
    return SyntheticSurvey(tx_pos=tx_pos, rx_pos=rx_pos, traces=traces, t0=0.0, dt=dt, f_min=0.6e9, f_max=3.0e9,
                           eps_r=eps_r, targets=targets)


def bench_masked_sar_ied(threads: int = 2, length: float = 12.0) -> dict:
    """Time masked SAR on the IED-size survey (`length` [m] along-track shortens it for quick runs); seconds, MB."""
    previous = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        return _bench(length)
    finally:
        numba.set_num_threads(previous)


def _bench(length: float) -> dict:
    cfg = ChainConfig()
    mask_along, mask_across = cfg.mask_along, DEFAULT_MASK_ACROSS[SEED000_ARRAY]
    n_positions = int(round(25_625 * length / 12.0))
    sv = synthetic_ied_survey(n_positions=n_positions, length=length)
    f_min, f_max = cfg.band if cfg.band else (sv.f_min, sv.f_max)  # as run_chain: the dataset's band
    x = np.round(np.arange(int(round(4.5 / cfg.dxy)) + 1) * cfg.dxy, 6)
    y = np.round(np.arange(int(round(length / cfg.dxy)) + 1) * cfg.dxy, 6)
    z = np.round(cfg.z_axis(), 6)
    args = dict(eps_r=sv.eps_r, mask_along=mask_along, mask_across=mask_across, f_min=f_min, f_max=f_max)
    # compile (or load the numba cache) outside the timed call
    masked_sar_image(sv.tx_pos[:64], sv.rx_pos[:64], sv.traces[:64], sv.t0, sv.dt, x[:2], y[:2], z[:2], **args)
    timing = StageTiming(trace_memory=cfg.trace_memory)  # run_chain traces its stages' memory by default
    c_start = time.process_time()
    with timing.stage("masked_sar"):
        img = masked_sar_image(sv.tx_pos, sv.rx_pos, sv.traces, sv.t0, sv.dt, x, y, z, **args)
    seconds, cpu = timing.seconds["masked_sar"], time.process_time() - c_start
    peak = timing.traced_peak_mb.get("masked_sar", float("nan"))
    # breakdown: the two preparation steps timed again on their own (CPU seconds)
    c0 = time.process_time()
    re, _, _, _ = _analytic_planes(sv.traces, sv.dt, f_min, f_max, 16.0)
    c1 = time.process_time()
    h = np.concatenate([sv.tx_pos[:, 2], sv.rx_pos[:, 2]])
    rho_max = math.hypot(mask_along / 2, mask_across / 2) + 0.13
    RefractionTable.build(sv.eps_r, rho_max, float(h.min()), float(h.max()), z)
    c2 = time.process_time()
    cpu_analytic, cpu_table = c1 - c0, c2 - c1
    cpu_kernel = max(cpu - cpu_analytic - cpu_table, 0.0)
    counts = scans_in_mask_count(sv.tx_pos, sv.rx_pos, x, y, mask_along, mask_across)
    pairs = float(counts.sum()) * z.size
    k = np.unravel_index(np.argmax(np.abs(img)), img.shape)
    nthr = numba.get_num_threads()
    return {
        "name": "masked_sar_ied",
        "seconds": seconds,
        "cpu_seconds": cpu,
        "peak_mb": peak_rss_mb(),
        "params": {"nx": x.size, "ny": y.size, "nz": z.size, "n_scans": int(sv.traces.shape[0]),
                   "n_samples": int(sv.traces.shape[1]), "mask_m": [mask_along, mask_across], "eps_r": sv.eps_r,
                   "threads": nthr, "voxel_scan_pairs": pairs,
                   "kernel_cpu_ns_per_pair": cpu_kernel / pairs * 1e9,
                   "cpu_s_analytic": cpu_analytic, "cpu_s_table": cpu_table, "cpu_s_kernel": cpu_kernel,
                   "analytic_samples": list(re.shape),
                   "traced_peak_mb": peak,
                   "peak_voxel": [float(x[k[0]]), float(y[k[1]]), float(z[k[2]])]},
        "note": (f"masked_sar_image; bound by the backprojection kernel: {cpu_kernel:.1f} of {cpu:.1f} CPU s "
                 f"({cpu_kernel / pairs * 1e9:.2f} ns per voxel-scan pair on one core, {pairs:.3g} pairs; "
                 f"per pair: bilinear (h, rho) delay lookups for both legs, then a gather of two complex "
                 f"samples and two complex FMAs, the gather loop does not vectorise); analytic signal "
                 f"{cpu_analytic:.1f} s, refraction table {cpu_table:.1f} s. Wall {seconds:.1f} s on {nthr} "
                 f"threads; wall > cpu / threads means the cores were shared with other work."),
    }


if __name__ == "__main__":
    import json
    import sys

    print(json.dumps(bench_masked_sar_ied(length=float(sys.argv[1]) if len(sys.argv) > 1 else 12.0), indent=1))
