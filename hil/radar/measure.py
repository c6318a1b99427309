"""Throughput figures of the radar link (hil/PROTOCOL.md): parser MB/s on garbage and on frames, pty frames/s.

`python -m hil.radar.measure` prints them as JSON. A measurement, not a test: the figures depend on the machine.
"""

from __future__ import annotations

import json
import logging
import math
import os
import sys
import time
import tty

import numpy as np

from hil.radar.client import RadarClient
from hil.radar.device import RadarDevice
from hil.radar.frame_format import AScanFrame, encode, frame_size
from hil.radar.serial_link import SerialLink
from hil.radar.settings import settings_for_preset
from hil.radar.stream_parser import StreamParser

logger = logging.getLogger(__name__)


def _best_rate(nbytes: int, run, repeats: int = 3) -> float:
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t)
    return nbytes / best / 1e6


def parser_throughput(n_frames: int = 5000, chunk: int = 4096, seed: int = 0) -> dict[str, float]:
    """Parser speed [MB/s] on random garbage and on back-to-back 512-int16 A-scan frames, fed in `chunk` B."""
    rng = np.random.default_rng(seed)
    frame = AScanFrame(1, 0, 0, 6, 0, 0, rng.integers(-3000, 3000, 512).astype("<i2"))
    frames = b"".join(encode(frame, k) for k in range(n_frames))
    garbage = rng.integers(0, 256, len(frames), dtype=np.uint8).tobytes()

    def feed(data: bytes) -> None:
        p = StreamParser()
        for i in range(0, len(data), chunk):
            p.feed(data[i:i + chunk])

    return {"garbage_MB_s": _best_rate(len(garbage), lambda: feed(garbage)),
            "frames_MB_s": _best_rate(len(frames), lambda: feed(frames)),
            "frames_per_s": _best_rate(n_frames, lambda: feed(frames)) * 1e6}


def pty_throughput(n_frames: int = 3000, timeout: float = 60.0) -> dict[str, float]:
    """Frames/s [1/s] a free-running device pushes through a pty to the client (12 x 512 int16 settings)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    device = RadarDevice(SerialLink(os.ttyname(slave)), speedup=math.inf).start()
    client = RadarClient(SerialLink(master))
    try:
        client.configure(settings_for_preset("array-3x4"))
        client.start()
        t = time.perf_counter()
        got = sum(1 for _ in client.frames(max_frames=n_frames, idle_timeout=2.0, duration=timeout))
        dt = time.perf_counter() - t
        client.stop()
        return {"frames": got, "seconds": dt, "frames_per_s": got / dt,
                "MB_s": got * frame_size(512) / dt / 1e6, "cadence_multiple": got / dt / 42.857,
                "crc_errors": client.link.parser.counters.crc_errors,
                "frames_missing": client.link.parser.counters.frames_missing}
    finally:
        device.close()
        client.link.close()
        os.close(slave)
        os.close(master)


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    sys.stdout.write(json.dumps({"parser": parser_throughput(), "pty": pty_throughput()}, indent=1) + "\n")
