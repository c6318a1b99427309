"""gprMax output files (`.out`, HDF5): one A-scan per file, or a merged B-scan (`*_merged.out`, `rxs/rx1/<field>`
of shape [iterations, traces]); several single-trace files of one model run are given as a directory or list.

Attributes read: `dt` [s], `Iterations`, `nrx`, `rxsteps` / `srcsteps` [m per trace, merged B-scans], the
receiver's `Position` [m] and the source `Position` in `srcs/src1` when present.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from gprsar.io.formats.common import FormatError, GprLine, check_file

logger = logging.getLogger(__name__)


def read_gprmax(path: str | Path, component: str = "Ez", rx: int = 1) -> GprLine:
    """A gprMax .out file (A-scan or merged B-scan) or a directory of .out A-scans as a GprLine."""
    p = Path(path)
    files = sorted(p.glob("*.out")) if p.is_dir() else [check_file(p, "gprMax output")]
    if not files:
        raise FormatError(f"{p}: directory holds no gprMax .out files")
    traces, rx_pos, src_pos, dt = [], [], [], None
    steps = (np.zeros(3), np.zeros(3))
    attrs: dict[str, Any] = {}
    for fp in files:
        try:
            with h5py.File(fp, "r") as f:
                if "dt" not in f.attrs or "rxs" not in f:
                    raise FormatError(f"{fp}: no 'dt' attribute or 'rxs' group: not a gprMax output file")
                name = f"rxs/rx{rx}/{component}"
                if name not in f:
                    have = sorted(f[f"rxs/rx{rx}"].keys()) if f"rxs/rx{rx}" in f else sorted(f["rxs"].keys())
                    raise FormatError(f"{fp}: no {name} (have {have})")
                d = float(f.attrs["dt"])
                if dt is not None and abs(d - dt) > 1e-18:
                    raise FormatError(f"{fp}: dt {d} s differs from {dt} s of the other files")
                dt = d
                a = np.asarray(f[name], dtype=np.float64)
                a = a[:, None] if a.ndim == 1 else a
                traces.append(a.T)
                rp = np.asarray(f[f"rxs/rx{rx}"].attrs.get("Position", np.zeros(3)), dtype=np.float64)
                sp = np.asarray(f["srcs/src1"].attrs.get("Position", rp)) if "srcs/src1" in f else rp
                rx_pos += [rp] * a.shape[1]
                src_pos += [np.asarray(sp, dtype=np.float64)] * a.shape[1]
                steps = (np.asarray(f.attrs.get("srcsteps", np.zeros(3)), dtype=np.float64),
                         np.asarray(f.attrs.get("rxsteps", np.zeros(3)), dtype=np.float64))
                attrs = {"gprmax_version": str(f.attrs.get("gprMax", "")),
                         "gprmax_title": str(f.attrs.get("Title", "")),
                         "gprmax_iterations": int(f.attrs.get("Iterations", a.shape[0])), "gprmax_component": component}
        except OSError as exc:
            raise FormatError(f"{fp}: not an HDF5 gprMax output file ({exc})") from exc
    samples = np.concatenate(traces, axis=0)
    n = len(samples)
    k = np.arange(n)[:, None]
    rxp, srp = np.array(rx_pos), np.array(src_pos)
    if len(files) == 1 and n > 1:  # merged B-scan: positions advance by the steps each trace
        srp = srp + k * steps[0]
        rxp = rxp + k * steps[1]
    mid = (rxp + srp) / 2
    dist = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(mid, axis=0), axis=1))] if n > 1 else np.zeros(1)
    attrs["gprmax_files"] = len(files)
    logger.info("%s: gprMax %s, %d traces x %d samples, dt %.4g ps", p, component, n, samples.shape[1], dt * 1e12)
    line = GprLine(samples=samples.astype(np.float32), dt=float(dt), t0=0.0, time=np.zeros(n), distance=dist,
                   antenna_separation=np.linalg.norm(rxp - srp, axis=1), frequency=0.0, source_format="gprmax-out",
                   header=attrs, tx_xyz=srp, rx_xyz=rxp)
    return line
