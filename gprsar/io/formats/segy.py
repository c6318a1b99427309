"""SEG-Y GPR lines through segyio (traces, sample interval, coordinates from the trace headers).

GPR sample intervals are below the microsecond resolution of SEG-Y's binary header (an integer in us, which
holds 0 for 100 ps): GPR software writes the interval scaled, commonly in ps or in 1e-3 ns units. The
`dt_scale` argument says how many seconds one binary-header interval unit is (default 1e-6, the SEG-Y
standard; 1e-12 for picoseconds). The recording delay (ms in the standard) is scaled the same way x 1e3.
Coordinates: sx/sy (source) and gx/gy (group) scaled by `SourceGroupScalar` (negative = divide).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from gprsar.io.formats.common import FormatError, GprLine, check_file

logger = logging.getLogger(__name__)


def _scaled(values: np.ndarray, scalar: np.ndarray) -> np.ndarray:
    """SEG-Y coordinate scalar applied (0 = 1, > 0 multiply, < 0 divide)."""
    s = scalar.astype(np.float64)
    f = np.where(s == 0, 1.0, np.where(s > 0, s, 1.0 / np.abs(np.where(s == 0, 1, s))))
    return values.astype(np.float64) * f


def read_segy(path: str | Path, dt_scale: float | None = None, frequency: float = 0.0) -> GprLine:
    """A SEG-Y file of one GPR line as a GprLine (dt_scale: seconds per header interval unit); FormatError if bad."""
    import segyio

    p = check_file(path, "SEG-Y")
    if p.stat().st_size < 3600:
        raise FormatError(f"{p}: {p.stat().st_size} bytes, shorter than the 3600-byte SEG-Y file headers")
    try:
        with segyio.open(str(p), "r", ignore_geometry=True) as f:
            samples = np.asarray(f.trace.raw[:], dtype=np.float32)
            interval = int(f.bin[segyio.BinField.Interval])
            fmt = int(f.bin[segyio.BinField.Format])
            h = {k: np.array([f.header[i][k] for i in range(f.tracecount)]) for k in (
                segyio.TraceField.SourceX, segyio.TraceField.SourceY, segyio.TraceField.GroupX,
                segyio.TraceField.GroupY, segyio.TraceField.SourceGroupScalar,
                segyio.TraceField.TRACE_SAMPLE_INTERVAL, segyio.TraceField.DelayRecordingTime)}
    except (RuntimeError, OSError, ValueError, IndexError) as exc:
        raise FormatError(f"{p}: segyio cannot read it ({type(exc).__name__}: {exc})") from exc
    if samples.ndim != 2 or len(samples) == 0:
        raise FormatError(f"{p}: no traces")
    if interval <= 0:
        interval = int(h[segyio.TraceField.TRACE_SAMPLE_INTERVAL][0])
    if interval <= 0:
        raise FormatError(f"{p}: no sample interval in the binary or trace headers")
    scale = dt_scale if dt_scale is not None else 1e-6
    dt = interval * scale
    sc = h[segyio.TraceField.SourceGroupScalar]
    sx, sy = _scaled(h[segyio.TraceField.SourceX], sc), _scaled(h[segyio.TraceField.SourceY], sc)
    gx, gy = _scaled(h[segyio.TraceField.GroupX], sc), _scaled(h[segyio.TraceField.GroupY], sc)
    n = len(samples)
    mid = np.stack([(sx + gx) / 2, (sy + gy) / 2, np.zeros(n)], axis=1)
    has_xy = bool(np.any(mid[:, :2] != 0))
    step = np.r_[0.0, np.cumsum(np.hypot(np.diff(mid[:, 0]), np.diff(mid[:, 1])))] if has_xy else np.zeros(n)
    header: dict[str, Any] = {"segy_interval_units": interval, "segy_dt_scale_s": scale, "segy_format": fmt,
                              "segy_traces": n}
    logger.info("%s: SEG-Y, %d traces x %d samples, dt %.4g s", p, n, samples.shape[1], dt)
    t0 = float(h[segyio.TraceField.DelayRecordingTime][0]) * scale * 1e3
    return GprLine(samples=samples, dt=dt, t0=t0, time=np.zeros(n), distance=step,
                   antenna_separation=np.hypot(gx - sx, gy - sy), frequency=frequency, source_format="segy",
                   header=header, positions_enu=mid if has_xy else None)
