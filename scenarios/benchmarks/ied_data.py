"""Synthetic data of the seed 000 IED acquisition (Sec. 4.2: 4.5 m x 12 m) for the chain benchmarks.

91 boustrophedon sweeps 0.05 m apart, 25,625 positions, two channels (1 TX, 2 RX +-0.15 m across track, common
mid-points +-0.075 m), positions jittered by 5 mm, 512 samples at 50 ps, closed-form band-limited (1-3 GHz)
echoes of point targets in eps_r = 4 soil at the exact refracted delay, already at h_ref (the traces are
equivalent-monostatic at their CMPs and hold no surface echo).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.fft as sfft

from gprsar.chain.early_preprocessing import band_window
from gprsar.chain.height_shift import refracted_range
from gprsar.chain.pipeline import ChainConfig
from gprsar.io.records import ScanRecords
from gprsar.scene import C0

IED_AREA = (0.0, 4.5, 0.0, 12.0)  # (x_min, x_max, y_min, y_max) [m]
IED_BAND = (1e9, 3e9)  # [Hz]


@dataclass
class IedData:
    """Synthetic IED-scenario traces at h_ref with their CMP positions, channel, direction and sweep."""

    traces: np.ndarray  # float32 [2 * n_pos, ns]
    cmp_xy: np.ndarray  # [2 * n_pos, 2] m
    channel: np.ndarray
    direction: np.ndarray  # +1 / -1 per scan
    sweep: np.ndarray  # sweep (line) index
    t0: float  # s
    dt: float  # s
    h_ref: float  # m
    eps_r: float


def build_ied(n_pos: int = 25_625, ns: int = 512, dt: float = 50e-12, t0: float = 6e-9, h_ref: float = 1.5,
              eps_r: float = 4.0, seed: int = 0) -> IedData:
    """The seed 000 IED acquisition: 91 sweeps over IED_AREA, n_pos positions x 2 channels, point targets."""
    rng = np.random.default_rng(seed)
    x0, x1, y0, y1 = IED_AREA
    lines = np.round(np.arange(x0, x1 + 1e-9, 0.05), 6)
    per = int(np.ceil(n_pos / lines.size))
    ys = np.linspace(y0, y1, per)
    xs, yy, dirs = [], [], []
    for i, x in enumerate(lines):
        d = 1 if i % 2 == 0 else -1
        xs.append(np.full(per, x))
        yy.append(ys if d > 0 else ys[::-1])
        dirs.append(np.full(per, d))
    pos = np.column_stack([np.concatenate(xs), np.concatenate(yy)])[:n_pos]
    direction = np.concatenate(dirs)[:n_pos].astype(np.int8)
    sweep = np.repeat(np.arange(lines.size), per)[:n_pos]
    pos += rng.normal(0.0, 0.005, pos.shape)
    cmp_xy = np.vstack([pos + [[-0.075, 0.0]], pos + [[0.075, 0.0]]])
    channel = np.repeat([0, 1], n_pos)
    direction = np.concatenate([direction, direction])
    sweep = np.concatenate([sweep, sweep])
    targets = [(1.0, 2.0, -0.05), (2.3, 5.1, -0.13), (3.5, 7.7, -0.10), (1.8, 9.6, -0.06), (3.0, 11.0, -0.2)]
    nfft = sfft.next_fast_len(2 * ns, real=True)
    f = sfft.rfftfreq(nfft, dt)
    w = band_window(f, *IED_BAND).astype(np.complex64)
    traces = np.empty((cmp_xy.shape[0], ns), np.float32)
    chunk = 8192
    for s in range(0, cmp_xy.shape[0], chunk):
        e = min(s + chunk, cmp_xy.shape[0])
        spec = np.zeros((e - s, f.size), np.complex64)
        for tx, ty, tz in targets:
            dist = np.hypot(cmp_xy[s:e, 0] - tx, cmp_xy[s:e, 1] - ty)
            tau = 2.0 * refracted_range(h_ref, -tz, dist, eps_r) / C0
            spec += np.exp(-2j * np.pi * f[None, :] * (tau[:, None] - t0)).astype(np.complex64)
        traces[s:e] = sfft.irfft(spec * w, n=nfft, axis=1)[:, :ns]
    traces += rng.normal(0, 1e-3, traces.shape).astype(np.float32)
    return IedData(traces, cmp_xy, channel, direction, sweep, t0, dt, h_ref, eps_r)


def ied_records(d: IedData) -> ScanRecords:
    """The IED data as ScanRecords (monostatic-equivalent channels at h_ref; no surface echo), in sweep order."""
    n = d.traces.shape[0]
    pos = np.column_stack([d.cmp_xy, np.full(n, d.h_ref)])
    order = np.lexsort((d.channel, d.sweep))
    return ScanRecords(samples=d.traces, time=np.arange(n, dtype=float), channel=d.channel.astype(np.int16),
                       tx_pos=pos, rx_pos=pos.copy(), flags=np.zeros(n, np.uint8),
                       channels=np.array([[0, 0], [0, 1]], np.int16), tx_offset_body=np.zeros((1, 3)),
                       rx_offset_body=np.zeros((2, 3)), dt=d.dt, t0=d.t0, f_min=IED_BAND[0], f_max=IED_BAND[1],
                       sweep=d.sweep.astype(np.int32), direction=d.direction).select(order)


def ied_chain_config(d: IedData, **overrides: Any) -> ChainConfig:
    """ChainConfig defaults plus what this data fixes: eps_r, h_ref, heights from the positions, the IED area.

    The traces hold no surface echo, so the heights come from the positions (height_source="position").
    """
    cfg = ChainConfig(eps_r=d.eps_r, h_ref=d.h_ref, height_source="position", area=IED_AREA)
    return dataclasses.replace(cfg, **overrides)
