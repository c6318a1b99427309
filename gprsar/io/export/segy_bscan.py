"""B-scans as SEG-Y (segyio): one file per channel, traces in acquisition order, antenna coordinates in the headers.

Sampling: SEG-Y's sample interval is an integer number of microseconds, too coarse for GPR, so (as GPR
software commonly does) the interval fields (binary header `Interval`, trace header `TRACE_SAMPLE_INTERVAL`)
hold dt in PICOSECONDS: every SEG-Y time is scaled by 1e6, and segyio's `f.samples` (nominally ms) reads in
nanoseconds. `DelayRecordingTime` (nominally ms) holds t0 in nanoseconds, rounded; the textual header states
the exact dt and t0. Samples are IEEE float32 (format 5).

Coordinates, in the run's projected CRS (default the local TM, i.e. ENU easting/northing; `--crs utm` for UTM),
scaled by `SourceGroupScalar` = -100 (centimetres): `SourceX/Y` TX, `GroupX/Y` RX, `CDP_X/Y` midpoint;
`SourceSurfaceElevation` / `ReceiverGroupElevation` the TX / RX ellipsoidal heights scaled by
`ElevationScalar` = -100; `CoordinateUnits` = 1 (length, metres). `FieldRecord` = sweep index (0 when the
dataset has no sweeps), `TRACE_SEQUENCE_LINE` and `CDP` = trace number from 1, `TraceNumber` = trace within its
sweep from 1, `offset` = TX-RX separation [cm].
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gprsar.geodesy import GeoReference

logger = logging.getLogger(__name__)

COORD_SCALAR = -100  # SEG-Y scalar: stored integers are centimetres
TIME_SCALE = 1e6  # SEG-Y "microseconds" hold picoseconds


def dt_to_header_ps(dt: float) -> int:
    """The sample interval dt [s] as the integer picoseconds of the SEG-Y interval fields (ValueError if not whole)."""
    ps = dt * 1e12
    if abs(ps - round(ps)) > 1e-6 * max(1.0, ps) or not 0 < round(ps) < 65536:
        raise ValueError(f"dt = {dt:g} s is not a whole number of picoseconds in 1..65535")
    return int(round(ps))


def write_segy(path: str | Path, samples: np.ndarray, dt: float, t0: float, tx_crs: np.ndarray, rx_crs: np.ndarray,
               *, sweep: np.ndarray | None = None, text: str = "") -> Path:
    """Write traces samples [N, Ns] (dt, t0 [s]) with TX/RX positions [N, 3] (E, N m; h m) as SEG-Y at `path`."""
    import segyio

    samples = np.ascontiguousarray(samples, dtype=np.float32)
    n, ns = samples.shape
    dt_ps = dt_to_header_ps(dt)
    spec = segyio.spec()
    spec.format = 5
    spec.samples = np.arange(ns) * dt_ps / 1000.0
    spec.tracecount = n
    spec.iline, spec.xline, spec.sorting = 189, 193, None
    mid = 0.5 * (tx_crs + rx_crs)
    cm = lambda v: np.round(np.asarray(v) * -COORD_SCALAR).astype(np.int64)  # noqa: E731
    sx, sy, gx, gy, cx, cy = (cm(tx_crs[:, 0]), cm(tx_crs[:, 1]), cm(rx_crs[:, 0]), cm(rx_crs[:, 1]), cm(mid[:, 0]),
                              cm(mid[:, 1]))
    se, ge = cm(tx_crs[:, 2]), cm(rx_crs[:, 2])
    off = cm(np.linalg.norm(tx_crs[:, :2] - rx_crs[:, :2], axis=1))
    if max(np.abs(a).max(initial=0) for a in (sx, sy, gx, gy, cx, cy, se, ge)) >= 2**31:
        raise ValueError("coordinates do not fit SEG-Y's 32-bit centimetre fields")
    sw = np.zeros(n, dtype=np.int64) if sweep is None else np.asarray(sweep, dtype=np.int64)
    in_sweep = np.zeros(n, dtype=np.int64)
    for k in np.unique(sw):
        sel = np.flatnonzero(sw == k)
        in_sweep[sel] = np.arange(1, sel.size + 1)
    delay_ns = int(round(t0 * 1e9))
    path = Path(path)
    with segyio.create(str(path), spec) as f:
        lines = [f"gprsar-twin B-scan export. {text}".strip(),
                 f"SAMPLE INTERVAL {dt * 1e12:.6g} PS: SEG-Y TIMES ARE SCALED BY 1E6 (US FIELDS HOLD PS)",
                 f"T0 {t0 * 1e12:.6g} PS (DELAY FIELD HOLDS NS). SAMPLES IEEE FLOAT32",
                 "COORDINATES CM (SCALAR -100): SOURCE=TX GROUP=RX CDP=MIDPOINT, ELEVATIONS ELLIPSOIDAL CM",
                 "FIELD RECORD = SWEEP, TRACE NUMBER = TRACE IN SWEEP"]
        f.text[0] = segyio.tools.create_text_header({k + 1: s[:76] for k, s in enumerate(lines)})
        f.bin.update({segyio.BinField.Interval: dt_ps, segyio.BinField.Samples: ns, segyio.BinField.Format: 5,
                      segyio.BinField.MeasurementSystem: 1, segyio.BinField.SEGYRevision: 0x0100,
                      segyio.BinField.Traces: 1})
        for i in range(n):
            f.header[i] = {
                segyio.TraceField.TRACE_SEQUENCE_LINE: i + 1, segyio.TraceField.TRACE_SEQUENCE_FILE: i + 1,
                segyio.TraceField.FieldRecord: int(sw[i]), segyio.TraceField.TraceNumber: int(in_sweep[i]),
                segyio.TraceField.CDP: i + 1, segyio.TraceField.offset: int(off[i]),
                segyio.TraceField.SourceGroupScalar: COORD_SCALAR, segyio.TraceField.ElevationScalar: COORD_SCALAR,
                segyio.TraceField.SourceX: int(sx[i]), segyio.TraceField.SourceY: int(sy[i]),
                segyio.TraceField.GroupX: int(gx[i]), segyio.TraceField.GroupY: int(gy[i]),
                segyio.TraceField.CDP_X: int(cx[i]), segyio.TraceField.CDP_Y: int(cy[i]),
                segyio.TraceField.SourceSurfaceElevation: int(se[i]),
                segyio.TraceField.ReceiverGroupElevation: int(ge[i]),
                segyio.TraceField.CoordinateUnits: 1, segyio.TraceField.DelayRecordingTime: delay_ns,
                segyio.TraceField.TRACE_SAMPLE_COUNT: ns, segyio.TraceField.TRACE_SAMPLE_INTERVAL: dt_ps,
            }
            f.trace[i] = samples[i]
    return path


def write_run_segy(dataset: str | Path, out_dir: str | Path, ref: GeoReference, *,
                   channels: Sequence[int] | None = None) -> list[Path]:
    """One SEG-Y per channel (bscans_chNN.sgy) from dataset.h5's measured A-scans and positions; the files."""
    from gprsar.io.dataset import read_dataset

    rec = read_dataset(dataset, with_truth=False, with_raw=False)
    wanted = np.unique(rec.channel) if channels is None else np.asarray(list(channels))
    out: list[Path] = []
    for c in wanted:
        sel = np.flatnonzero(rec.channel == c)
        if sel.size == 0:
            logger.warning("%s: no A-scan of channel %d", dataset, c)
            continue
        tx, rx = ref.enu_to_crs(rec.tx_pos[sel]), ref.enu_to_crs(rec.rx_pos[sel])
        out.append(write_segy(Path(out_dir) / f"bscans_ch{int(c):02d}.sgy", rec.samples[sel], rec.dt, rec.t0, tx, rx,
                              sweep=None if rec.sweep is None else rec.sweep[sel],
                              text=f"CHANNEL {int(c)} CRS {ref.crs}"))
    return out
