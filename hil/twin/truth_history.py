"""The twin's true reference-point pose over the last seconds, for the virtual radar (thread safe).

The real-time driver appends the truth of every control step (t = k dt, as TwinState); `at(t)` gives the pose
at any time inside the kept window by cubic Hermite position and normalised quaternion interpolation (the
offline trigger timeline's interpolators), or None while t is not yet simulated or already forgotten.
"""

from __future__ import annotations

import threading

import numpy as np

from sim.trigger.radar_trigger import interp_hermite, interp_quat


class TruthHistory:
    """Ring of (t [s], position [m ENU], velocity [m/s ENU], q body FLU -> ENU) of the last `capacity` steps."""

    def __init__(self, capacity: int = 30_000) -> None:
        """capacity: control steps kept (30000 = 300 s at 100 Hz: how far the radar may fall behind)."""
        self.capacity = int(capacity)
        self._t = np.full(self.capacity, np.nan)
        self._x = np.zeros((self.capacity, 10))  # p 3, v 3, q 4
        self._n = 0  # rows ever appended
        self._lock = threading.Lock()

    def append(self, t: float, pos_enu: np.ndarray, vel_enu: np.ndarray, q_body_to_enu: np.ndarray) -> None:
        """One control step's truth (times increasing)."""
        with self._lock:
            j = self._n % self.capacity
            self._t[j] = t
            self._x[j, 0:3] = pos_enu
            self._x[j, 3:6] = vel_enu
            self._x[j, 6:10] = q_body_to_enu
            self._n += 1

    @property
    def latest_t(self) -> float:
        """Time of the newest step [s] (nan before the first)."""
        with self._lock:
            return float(self._t[(self._n - 1) % self.capacity]) if self._n else float("nan")

    @property
    def oldest_t(self) -> float:
        """Time of the oldest step still kept [s] (nan before the first)."""
        with self._lock:
            if not self._n:
                return float("nan")
            return float(self._t[(self._n - min(self._n, self.capacity)) % self.capacity])

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(positions [n, 3], quaternions [n, 4]) at times t [s]; None unless every t is inside the window."""
        t = np.asarray(t, dtype=np.float64).ravel()
        with self._lock:
            m = min(self._n, self.capacity)
            if m < 2:
                return None
            start = self._n - m
            idx = (start + np.arange(m)) % self.capacity
            ts, xs = self._t[idx], self._x[idx]
        if t.min() < ts[0] or t.max() > ts[-1]:
            return None
        return interp_hermite(ts, xs[:, 0:3], xs[:, 3:6], t), interp_quat(ts, xs[:, 6:10], t)
