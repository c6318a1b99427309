"""Sensors & Software pulseEKKO `.DT1` traces with their `.HD` text header (common-offset lines and WARR/CMP).

DT1: per trace a 128-byte header of 32 little-endian float32 (0 trace number, 1 position, 2 points, 3 topography,
5 bytes per point, 6 sample interval [ps] on pulseEKKO PRO files, 7 stacks, 8-13 GPS x/y/z as float64 pairs,
23 time of day [s after midnight]) followed by the points as int16 (2 bytes) or float32 (4 bytes).
HD: "NAME = value" lines; TOTAL TIME WINDOW [ns], TIMEZERO AT POINT (1-based, fractional), STEP SIZE USED and
positions in POSITION UNITS (m or ft), ANTENNA SEPARATION, NOMINAL FREQUENCY [MHz], SURVEY MODE.

Quirks (pinned in tests/test_formats_pulseekko.py): the sample interval is window / points (1200 ns / 1500 =
800 ps, the value in trace-header word 6), not window / (points - 1); a WARR file's HD says STARTING POSITION
0.6 m while its trace headers count offsets from 0.0 (164 traces at 0.1 m span 16.3 m): the offsets follow the
HD, evenly from STARTING to FINAL POSITION over the traces (as GPRPy does), and both values stay in the attrs.
"""

from __future__ import annotations

import datetime as _dt
import logging
import re
from pathlib import Path
from typing import Any

import numpy as np

from gprsar.io.formats.common import FormatError, GprLine, check_file

logger = logging.getLogger(__name__)

FT = 0.3048  # metres per international foot
UNITS = {"m": 1.0, "metres": 1.0, "meters": 1.0, "ft": FT, "feet": FT, "cm": 0.01, "in": 0.0254}
TRACE_HEADER_BYTES = 128


def read_hd(path: str | Path) -> dict[str, str]:
    """The `NAME = value` entries of a pulseEKKO .HD header (names upper case), plus `_date` and `_system`."""
    p = check_file(path, "pulseEKKO HD")
    text = p.read_text(errors="replace")
    out: dict[str, str] = {}
    for line in text.splitlines():
        if "=" in line:
            k, v = line.split("=", 1)
            out[k.strip().upper()] = v.strip()
        elif re.fullmatch(r"\s*\d{4}-\d{2}-\d{2}\s*", line):
            out["_date"] = line.strip()
        elif "collected with" in line.lower():
            out["_system"] = line.strip()
    return out


def _num(hd: dict[str, str], key: str, path: Path, default: float | None = None) -> float:
    """A numeric HD entry (FormatError if missing and no default)."""
    if key not in hd:
        if default is not None:
            return default
        raise FormatError(f"{path}: HD header has no '{key}' entry")
    try:
        return float(hd[key].split()[0])
    except (ValueError, IndexError) as exc:
        raise FormatError(f"{path}: HD entry '{key}' = {hd[key]!r} is not a number") from exc


def read_dt1(path: str | Path, hd_path: str | Path | None = None) -> GprLine:
    """A pulseEKKO .DT1 file and its .HD header (same name by default) as a GprLine; FormatError if bad."""
    p = check_file(path, "pulseEKKO DT1")
    hp = Path(hd_path) if hd_path is not None else next(
        (q for q in (p.with_suffix(".HD"), p.with_suffix(".hd")) if q.is_file()), p.with_suffix(".HD"))
    if not hp.is_file():
        raise FileNotFoundError(2, f"no pulseEKKO .HD header beside {p.name} (it holds the sampling)", str(hp))
    hd = read_hd(hp)
    n_hd = int(_num(hd, "NUMBER OF TRACES", hp))
    ns = int(_num(hd, "NUMBER OF PTS/TRC", hp))
    window = _num(hd, "TOTAL TIME WINDOW", hp) * 1e-9
    if ns < 2 or window <= 0:
        raise FormatError(f"{hp}: {ns} points per trace, time window {window} s: not a usable header")
    raw = np.fromfile(p, dtype=np.uint8)
    nbytes = 2
    if len(raw) >= TRACE_HEADER_BYTES:
        first = raw[:TRACE_HEADER_BYTES].view("<f4")
        if int(first[2]) != ns:
            raise FormatError(f"{p}: trace 1 header says {first[2]:g} points, the HD {ns}")
        nbytes = int(first[5]) if int(first[5]) in (2, 4) else 2
    rec = TRACE_HEADER_BYTES + nbytes * ns
    if len(raw) < rec:
        raise FormatError(f"{p}: {len(raw)} bytes, less than one {rec}-byte trace")
    n = len(raw) // rec
    if len(raw) % rec:
        logger.warning("%s: %d trailing bytes after %d whole traces (file cut short?) are ignored", p,
                       len(raw) % rec, n)
    if n != n_hd:
        logger.warning("%s: %d traces in the file, %d in the HD; using %d", p, n, n_hd, n)
    recs = raw[:n * rec].reshape(n, rec)
    th = recs[:, :TRACE_HEADER_BYTES].copy().view("<f4")
    samples = recs[:, TRACE_HEADER_BYTES:].copy().view("<i2" if nbytes == 2 else "<f4").astype(np.float32)
    dt = window / ns
    tz_point = _num(hd, "TIMEZERO AT POINT", hp, 1.0)  # 1-based sample of time zero
    unit_name = hd.get("POSITION UNITS", "m").strip().lower()
    if unit_name not in UNITS:
        raise FormatError(f"{hp}: unknown POSITION UNITS {unit_name!r} (known: {sorted(UNITS)})")
    unit = UNITS[unit_name]
    start = _num(hd, "STARTING POSITION", hp, float(th[0, 1])) * unit
    final = _num(hd, "FINAL POSITION", hp, float(th[-1, 1])) * unit
    step = _num(hd, "STEP SIZE USED", hp, 0.0) * unit
    sep = _num(hd, "ANTENNA SEPARATION", hp, 0.0) * unit
    freq = _num(hd, "NOMINAL FREQUENCY", hp, 0.0) * 1e6
    mode = hd.get("SURVEY MODE", "Reflection")
    positions = np.linspace(start, final, n) if n > 1 else np.array([start])
    warr = "warr" in str(p).lower() or "cmp" in mode.lower() or "warr" in mode.lower()
    if warr:  # a WARR gather: TX fixed at 0, RX walked away; offset = position, midpoint = offset / 2
        separation = positions
        distance = positions / 2
    else:
        distance = positions - start
        separation = np.full(n, sep)
    tod = th[:, 23].astype(np.float64)
    time = tod - tod[0] if np.all(np.isfinite(tod)) else np.zeros(n)
    start_utc = None
    if "_date" in hd and np.isfinite(tod[0]):
        try:
            day = _dt.datetime.strptime(hd["_date"], "%Y-%m-%d").replace(tzinfo=_dt.timezone.utc)
            start_utc = day.timestamp() + float(tod[0])  # the logger's clock; UTC assumed
        except ValueError:
            logger.warning("%s: date %r not understood", hp, hd["_date"])
    header: dict[str, Any] = {
        "pulseekko_system": hd.get("_system", ""), "pulseekko_date": hd.get("_date", ""),
        "pulseekko_traces": n_hd, "pulseekko_points": ns, "pulseekko_time_window_s": window,
        "pulseekko_timezero_point": tz_point, "pulseekko_start_position_m": start,
        "pulseekko_final_position_m": final, "pulseekko_step_m": step, "pulseekko_position_units": unit_name,
        "pulseekko_frequency_hz": freq, "pulseekko_antenna_separation_m": sep, "pulseekko_survey_mode": mode,
        "pulseekko_stacks": int(_num(hd, "NUMBER OF STACKS", hp, 0.0)),
        "pulseekko_pulser_voltage_v": _num(hd, "PULSER VOLTAGE (V)", hp, 0.0), "pulseekko_warr": bool(warr),
    }
    line = GprLine(samples=samples, dt=dt, t0=-(tz_point - 1.0) * dt, time=time, distance=distance,
                   antenna_separation=separation, frequency=freq, source_format="pulseekko-dt1",
                   start_utc=start_utc, header=header)
    logger.info("%s: pulseEKKO %s, %d traces x %d points, dt %.4g ps, %s", p, mode, n, ns, dt * 1e12,
                "WARR" if warr else "common offset")
    return line
