"""MAVLink telemetry log (.tlog) writer: per message an 8-byte big-endian Unix time [us] then the raw packet.

This is the format pymavlink (mavutil.mavlink_connection("x.tlog")), MAVProxy and QGroundControl read; like
pymavlink's own writer the two low bits of the timestamp are cleared (they carry a link number there).
"""

from __future__ import annotations

import logging
import os
import struct
import threading
import time
from typing import Any

logger = logging.getLogger(__name__)


class TlogWriter:
    """Append MAVLink packets with their wall-clock time to a .tlog file (thread-safe)."""

    def __init__(self, path: str | os.PathLike, *, append: bool = False):
        """Open `path` for writing (or appending)."""
        self.path = os.fspath(path)
        self._f = open(self.path, "ab" if append else "wb")
        self._lock = threading.Lock()
        self.count = 0

    def write(self, msg: Any, t_wall: float | None = None) -> None:
        """Write one pymavlink message stamped `t_wall` [s, Unix] (default: its receive time, else now)."""
        t = t_wall if t_wall is not None else getattr(msg, "_timestamp", None) or time.time()
        buf = msg.get_msgbuf()
        if not buf:
            return
        usec = int(t * 1e6) & ~3
        with self._lock:
            if self._f.closed:
                return
            self._f.write(struct.pack(">Q", usec) + bytes(buf))
            self.count += 1

    def flush(self) -> None:
        """Flush to disk."""
        with self._lock:
            if not self._f.closed:
                self._f.flush()

    def close(self) -> None:
        """Flush and close."""
        with self._lock:
            if not self._f.closed:
                self._f.close()
        logger.info("wrote %d messages to %s", self.count, self.path)

    def __enter__(self) -> "TlogWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
