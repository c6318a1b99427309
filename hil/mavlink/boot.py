"""The vehicle's boot clock seen from the bench: boot count, reboots and clock jumps.

Fed with (bench receive time [s, monotonic], vehicle boot time [s]) of each autopilot message with a time_boot_ms
(`boot_time_s`; not time_usec: it may be Unix time, a uint32 that wraps every 71.6 min (SERVO_OUTPUT_RAW) or
a sensor time that stops while the sensor does (ArduPilot's GPS_RAW_INT is the last fix time)). Two rules find
a reboot:
  * backwards: the boot clock reads more than `reboot_threshold_s` below the latest reading;
  * behind the silence: after the bench *saw its socket empty* for q s since the latest reading (`t_quiet`, so a
    bench-side stall that only delays queued messages does not count), an unrebooted vehicle's clock has run at
    least (1 - rate_tolerance) x rate x q further; a reading more than `reboot_threshold_s` below that is a new boot.
    This finds a reboot during a link loss long enough for the new boot's clock to have passed the old one's.
`rate` (vehicle s per bench s: 1 for hardware, the speed-up for a faster-than-real-time twin) is the Theil-Sen
slope of the current boot's readings once they span `rate_min_span_s`; before that only the backwards rule
applies. A reading ahead of the latest + rate x elapsed by more than `clock_jump_threshold_s` (plus the rate
tolerance) is a clock jump. Set `clock_runs_in_gaps=False` for a vehicle whose clock may pause while silent
(lockstep SITL): the behind-the-silence rule is then off.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np

logger = logging.getLogger(__name__)


def boot_time_s(msg: Any) -> float | None:
    """Vehicle time since boot [s] of a message: its time_boot_ms, None if it has none."""
    ms = getattr(msg, "time_boot_ms", None)
    return None if ms is None else ms * 1e-3


@dataclass(frozen=True)
class BootChange:
    """A reboot or a clock jump found by BootTracker.update; detail holds the readings [ms] and the rule."""

    kind: str  # "reboot" or "clock_jump"
    detail: dict[str, Any] = field(default_factory=dict)


class BootTracker:
    """Boot count, reboots and clock jumps of one vehicle from its boot-time readings (see the module doc)."""

    def __init__(self, *, reboot_threshold_s: float = 1.0, clock_jump_threshold_s: float = 1.0,
                 rate_tolerance: float = 0.2, rate_min_span_s: float = 2.0, clock_runs_in_gaps: bool = True,
                 history: int = 64, history_step_s: float = 0.25) -> None:
        """Thresholds [s]; rate_tolerance [-] (0..1); rate_min_span_s, history_step_s [s bench]; history [samples]."""
        if not 0.0 <= rate_tolerance < 1.0:
            raise ValueError("rate_tolerance must be in [0, 1)")
        self.reboot_threshold_s, self.clock_jump_threshold_s = reboot_threshold_s, clock_jump_threshold_s
        self.rate_tolerance, self.rate_min_span_s = rate_tolerance, rate_min_span_s
        self.clock_runs_in_gaps = clock_runs_in_gaps
        self.history, self.history_step_s = history, history_step_s
        self.boots = 0  # boots seen: 1 from the first reading, +1 per reboot
        self.latest: tuple[float, float] | None = None  # (bench [s], boot [s]) of the latest reading
        self.rate: float | None = None  # vehicle s per bench s of the current boot (None until it spans enough)
        self._hist: list[tuple[float, float]] = []

    def update(self, t_bench: float, boot_s: float, t_quiet: float | None = None) -> BootChange | None:
        """Add one reading; t_quiet [s bench]: latest time the bench saw its socket empty before receiving it."""
        if self.latest is None:
            self.boots = 1
            self._restart(t_bench, boot_s)
            return None
        t0, b0 = self.latest
        back = b0 - boot_s
        quiet = 0.0
        if self.clock_runs_in_gaps and self.rate is not None and t_quiet is not None:
            quiet = max(0.0, min(t_quiet, t_bench) - t0)
        least = b0 + (1.0 - self.rate_tolerance) * (self.rate or 0.0) * quiet  # least reading without a reboot
        if least - boot_s > self.reboot_threshold_s:
            self.boots += 1
            ch = BootChange("reboot", {
                "previous_boot_ms": int(round(b0 * 1e3)), "new_boot_ms": int(round(boot_s * 1e3)),
                "rule": "backwards" if back > self.reboot_threshold_s else "behind_silence",
                "least_expected_ms": int(round(least * 1e3)), "silent_s": quiet, "rate": self.rate,
                "boot": self.boots})
            self._restart(t_bench, boot_s)
            return ch
        rate = self.rate if self.rate is not None else 1.0
        gap = t_bench - t0
        jump = boot_s - b0 - rate * gap
        slack = self.rate_tolerance * rate * gap if self.rate is not None else 0.0
        if jump - slack > self.clock_jump_threshold_s:
            ch = BootChange("clock_jump", {"previous_boot_ms": int(round(b0 * 1e3)),
                                           "new_boot_ms": int(round(boot_s * 1e3)), "jump_s": jump,
                                           "rate": self.rate})
            self._restart(t_bench, boot_s)
            return ch
        if back > 0:  # a little out of order between message types: keep the latest
            return None
        self.latest = (t_bench, boot_s)
        if t_bench - self._hist[-1][0] >= self.history_step_s:
            self._hist.append((t_bench, boot_s))
            del self._hist[:-self.history]
            self._fit_rate()
        return None

    def _restart(self, t_bench: float, boot_s: float) -> None:
        """A new clock reference (first reading, reboot, jump): the rate is estimated again."""
        self.latest = (t_bench, boot_s)
        self._hist = [(t_bench, boot_s)]
        self.rate = None

    def _fit_rate(self) -> None:
        h = np.array(self._hist)
        if h[-1, 0] - h[0, 0] < self.rate_min_span_s:
            return
        i, j = np.triu_indices(len(h), 1)
        dt = h[j, 0] - h[i, 0]
        ok = dt > 0.5 * self.rate_min_span_s  # pairs far enough apart that receive jitter is small
        slopes = (h[j, 1] - h[i, 1])[ok] / dt[ok]
        rate = float(np.median(slopes)) if slopes.size else 0.0
        self.rate = rate if rate > 0 else None
