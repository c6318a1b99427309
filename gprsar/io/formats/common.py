"""What every format reader returns: one GPR line in SI units, plus the error readers raise on a bad file."""

from __future__ import annotations

import contextlib
import io
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np

logger = logging.getLogger(__name__)


class FormatError(ValueError):
    """A file that is not, or not a valid, recording of the format its reader reads (names file and problem)."""


@dataclass
class GprLine:
    """One GPR line: traces on a common time axis, their along-line distance and antenna offsets (SI units)."""

    samples: np.ndarray  # float32 [N, Ns] trace amplitudes (raw counts, DC removed where the format is unsigned)
    dt: float  # sample interval [s]
    t0: float  # time of sample 0 relative to time zero (the direct wave / trigger) [s]; -timezero
    time: np.ndarray  # float64 [N] trace acquisition time from the line start [s]
    distance: np.ndarray  # float64 [N] along-line position of the antenna midpoint [m]
    antenna_separation: np.ndarray  # float64 [N] TX-RX offset along the line [m] (per trace: WARR gathers vary)
    frequency: float  # nominal antenna centre frequency [Hz]
    source_format: str  # "gssi-dzt", "pulseekko-dt1", "mala-rd3", "segy", "gprmax-out"
    start_utc: float | None = None  # POSIX time of trace 0 [s], when the file records it
    header: dict[str, Any] = field(default_factory=dict)  # header values (SI, names carry units), for attrs
    marks: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # trace indices of user marks
    positions_enu: np.ndarray | None = None  # float64 [N, 3] midpoint positions already in a projected frame [m]
    source_crs: str | None = None  # CRS of positions_enu before the shift to the first fix (e.g. "EPSG:32613")
    tx_xyz: np.ndarray | None = None  # float64 [N, 3] TX positions in the model / projected frame [m], if known
    rx_xyz: np.ndarray | None = None  # float64 [N, 3] RX positions, same frame [m]
    fixes: dict[str, np.ndarray] | None = None  # GNSS fixes stored with the line: trace, lat/lon [deg], alt [m]

    def __post_init__(self) -> None:
        """Check shapes and sampling (FormatError on an inconsistent line)."""
        s = np.asarray(self.samples)
        if s.ndim != 2 or s.shape[0] < 1 or s.shape[1] < 2:
            raise FormatError(f"{self.source_format}: need at least one trace of >= 2 samples, got {s.shape}")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise FormatError(f"{self.source_format}: sample interval must be > 0 s, got {self.dt}")
        n = s.shape[0]
        for name in ("time", "distance", "antenna_separation"):
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.shape != (n,):
                raise FormatError(f"{self.source_format}: {name} has shape {a.shape}, expected ({n},)")
            if not np.all(np.isfinite(a)):
                raise FormatError(f"{self.source_format}: non-finite {name} values in the file's headers")
            setattr(self, name, a)
        self.samples = s.astype(np.float32, copy=False)

    @property
    def n_traces(self) -> int:
        """Number of traces N."""
        return int(self.samples.shape[0])

    @property
    def n_samples(self) -> int:
        """Samples per trace Ns."""
        return int(self.samples.shape[1])


def check_file(path: str | Path, what: str) -> Path:
    """`path` as a Path; FileNotFoundError if missing, FormatError if empty."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(2, f"no such {what} file", str(p))
    if p.stat().st_size == 0:
        raise FormatError(f"{p}: empty file, not a {what} file")
    return p


@contextlib.contextmanager
def stdout_to_log(log: logging.Logger, level: int = logging.DEBUG) -> Iterator[None]:
    """Send what a third-party reader prints to stdout into `log` instead (one record per line)."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        yield
    for line in buf.getvalue().splitlines():
        if line.strip():
            log.log(level, "%s", line.strip())
