"""MALÅ `.rd3` (int16) / `.rd7` (int32) traces with their `.rad` text header (RAMAC, ProEx, GX).

RAD: "KEY:value" lines; SAMPLES, FREQUENCY [MHz, sampling], TIMEWINDOW [ns], LAST TRACE (count - 1),
DISTANCE INTERVAL [m], ANTENNAS (e.g. "500 MHz Shielded"), ANTENNA SEPARATION [m], TIME INTERVAL [s].
Traces are stored one after another, SAMPLES values each, no trace headers.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path
from typing import Any

import numpy as np

from gprsar.io.formats.common import FormatError, GprLine, check_file

logger = logging.getLogger(__name__)


def read_rad(path: str | Path) -> dict[str, str]:
    """The `KEY:value` entries of a MALÅ .rad header (keys upper case)."""
    p = check_file(path, "MALA RAD")
    out: dict[str, str] = {}
    for line in p.read_text(errors="replace").splitlines():
        if ":" in line:
            k, v = line.split(":", 1)
            out[k.strip().upper()] = v.strip()
    return out


def _f(rad: dict[str, str], key: str, path: Path, default: float | None = None) -> float:
    """A numeric RAD entry (FormatError if missing and no default)."""
    if key not in rad:
        if default is not None:
            return default
        raise FormatError(f"{path}: RAD header has no '{key}' entry")
    try:
        return float(rad[key].split()[0])
    except (ValueError, IndexError) as exc:
        raise FormatError(f"{path}: RAD entry '{key}' = {rad[key]!r} is not a number") from exc


def read_rd3(path: str | Path) -> GprLine:
    """A MALÅ .rd3/.rd7 file with its .rad header (same name) as a GprLine; FormatError if bad."""
    p = check_file(path, "MALA RD3")
    rp = next((q for q in (p.with_suffix(".rad"), p.with_suffix(".RAD")) if q.is_file()), p.with_suffix(".rad"))
    if not rp.is_file():
        raise FileNotFoundError(2, f"no MALA .rad header beside {p.name} (it holds the sampling)", str(rp))
    rad = read_rad(rp)
    ns = int(_f(rad, "SAMPLES", rp))
    fs = _f(rad, "FREQUENCY", rp) * 1e6
    if ns < 2 or fs <= 0:
        raise FormatError(f"{rp}: SAMPLES {ns}, FREQUENCY {fs} Hz: not a usable header")
    dtype = "<i4" if p.suffix.lower() == ".rd7" else "<i2"
    raw = np.fromfile(p, dtype=np.uint8)
    rec = ns * np.dtype(dtype).itemsize
    n = len(raw) // rec
    if n < 1:
        raise FormatError(f"{p}: {len(raw)} bytes, less than one {rec}-byte trace")
    if len(raw) % rec:
        logger.warning("%s: %d trailing bytes after %d traces are ignored", p, len(raw) % rec, n)
    n_rad = int(_f(rad, "LAST TRACE", rp, n - 1)) + 1
    if n_rad != n:
        logger.warning("%s: %d traces in the file, %d in the RAD", p, n, n_rad)
    samples = raw[:n * rec].view(dtype).reshape(n, ns).astype(np.float32)
    step = _f(rad, "DISTANCE INTERVAL", rp, 0.0)
    tint = _f(rad, "TIME INTERVAL", rp, 0.0)
    m = re.search(r"(\d+(?:\.\d+)?)\s*MHz", rad.get("ANTENNAS", ""), re.I)
    freq = float(m.group(1)) * 1e6 if m else 0.0
    sep = _f(rad, "ANTENNA SEPARATION", rp, 0.0)
    header: dict[str, Any] = {"mala_samples": ns, "mala_sampling_frequency_hz": fs, "mala_traces": n_rad,
                              "mala_distance_interval_m": step, "mala_time_interval_s": tint,
                              "mala_antennas": rad.get("ANTENNAS", ""), "mala_antenna_separation_m": sep,
                              "mala_time_window_s": _f(rad, "TIMEWINDOW", rp, ns / fs * 1e9) * 1e-9}
    logger.info("%s: MALA %s, %d traces x %d samples", p, header["mala_antennas"], n, ns)
    return GprLine(samples=samples, dt=1.0 / fs, t0=0.0, time=np.arange(n) * tint, distance=np.arange(n) * step,
                   antenna_separation=np.full(n, sep), frequency=freq, source_format="mala-rd3", header=header)
