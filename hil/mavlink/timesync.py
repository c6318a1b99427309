"""Bench <-> vehicle clock offset and drift from TIMESYNC exchanges.

We send TIMESYNC(tc1=0, ts1=bench ns); the vehicle answers tc1=its ns, ts1 echoed. With the round trip
rtt = t_rx - ts1, the offset (vehicle - bench) is tc1 - (ts1 + rtt/2). Drift is the Theil-Sen slope (robust to
outliers) of offset against bench time over the last `window` samples; a sample off the fit by more than
`jump_threshold_s` is a clock jump: the window restarts there and the jump is recorded. A vehicle reboot
(`restart()`, called by hil.mavlink.telemetry on the link's "reboot" event) empties the window too.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass

import numpy as np
from scipy.stats import theilslopes

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class SyncSample:
    """One exchange: bench time at mid round trip [s, monotonic], offset vehicle - bench [s], round trip [s]."""

    t_bench: float
    offset: float
    rtt: float


class ClockSync:
    """Offset/drift estimator; feed it replies with `on_reply(tc1_ns, ts1_ns, t_rx_ns)`."""

    def __init__(self, window: int = 50, jump_threshold_s: float = 0.5, max_rtt_s: float = 0.5):
        """Window in samples; thresholds in s."""
        self.window, self.jump_threshold_s, self.max_rtt_s = window, jump_threshold_s, max_rtt_s
        self.samples: list[SyncSample] = []
        self.jumps: list[tuple[float, float]] = []  # (bench time [s], jump [s])
        self.restarts: list[float] = []  # bench times [s] of restart()
        self.rejected = 0
        self._lock = threading.Lock()

    @staticmethod
    def now_ns() -> int:
        """Bench clock [ns] used for ts1 (time.monotonic_ns)."""
        return time.monotonic_ns()

    def on_reply(self, tc1_ns: int, ts1_ns: int, t_rx_ns: int | None = None) -> SyncSample | None:
        """Add one TIMESYNC reply; returns its sample (None if rejected: rtt negative or too long)."""
        t_rx_ns = self.now_ns() if t_rx_ns is None else t_rx_ns
        rtt = (t_rx_ns - ts1_ns) * 1e-9
        if not 0 <= rtt <= self.max_rtt_s:
            self.rejected += 1
            return None
        s = SyncSample((ts1_ns + (t_rx_ns - ts1_ns) / 2) * 1e-9, (tc1_ns - ts1_ns) * 1e-9 - rtt / 2, rtt)
        with self._lock:
            if len(self.samples) >= 3:
                predicted = self._predict_locked(s.t_bench)
                if abs(s.offset - predicted) > self.jump_threshold_s:
                    self.jumps.append((s.t_bench, s.offset - predicted))
                    logger.warning("vehicle clock jump of %.3f s", s.offset - predicted)
                    self.samples = []
            self.samples.append(s)
            del self.samples[:-self.window]
        return s

    def restart(self, t_bench: float) -> None:
        """Forget the samples (the vehicle rebooted at bench time t_bench [s]): its clock is a new one."""
        with self._lock:
            self.samples = []
            self.restarts.append(t_bench)
        logger.info("clock sync restarted (vehicle reboot)")

    def _fit_locked(self) -> tuple[float, float, float]:
        t = np.array([s.t_bench for s in self.samples])
        o = np.array([s.offset for s in self.samples])
        if len(t) < 3 or np.ptp(t) <= 0:
            return 0.0, float(np.median(o)), float(t.mean())
        t0 = float(t.mean())
        slope, intercept, _, _ = theilslopes(o, t - t0)
        return float(slope), float(intercept), t0

    def _predict_locked(self, t_bench: float) -> float:
        slope, intercept, t0 = self._fit_locked()
        return intercept + slope * (t_bench - t0)

    @property
    def ready(self) -> bool:
        """True once there is at least one sample."""
        return bool(self.samples)

    def offset(self, t_bench: float | None = None) -> float:
        """Offset vehicle - bench [s] at bench time t_bench [s, monotonic] (default now)."""
        with self._lock:
            if not self.samples:
                raise RuntimeError("no TIMESYNC sample yet")
            return self._predict_locked(time.monotonic() if t_bench is None else t_bench)

    @property
    def drift(self) -> float:
        """Drift of the vehicle clock against the bench [s/s] (1e-6 = 1 ppm)."""
        with self._lock:
            return self._fit_locked()[0] if self.samples else 0.0

    def vehicle_to_bench(self, t_vehicle: float) -> float:
        """Bench monotonic time [s] of vehicle time t_vehicle [s] (one fixed-point step is exact to ~1e-12)."""
        t = t_vehicle - self.offset()
        return t_vehicle - self.offset(t)
