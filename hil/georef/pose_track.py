"""The vehicle's pose from its telemetry, on the vehicle clock, interpolated to acquisition times.

Positions (LOCAL_POSITION_NED, converted once to ENU at the MAVLink boundary, with its velocity) are
interpolated by cubic Hermite, attitudes (ATTITUDE_QUATERNION as body FLU -> ENU) by normalised linear
interpolation, both never extrapolated: a time before the first or after the last sample, or between two
samples further apart than `max_gap_s`, has no pose (NaN, `ok` False) instead of an invented one. The RTK
state at a time is the GPS_RAW_INT fix type last received at or before it (gprsar.io.flags quality codes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gprsar.io import flags as F
from sim.trigger.radar_trigger import interp_hermite, interp_quat

def fix_quality(fix_type: np.ndarray) -> np.ndarray:
    """gprsar.io.flags position-quality code of GPS_RAW_INT fix types (6 RTK fixed, 5 RTK float, else none)."""
    f = np.asarray(fix_type, dtype=np.int64)
    return np.where(f == 6, F.POS_RTK_FIXED, np.where(f == 5, F.POS_RTK_FLOAT, F.POS_NONE)).astype(np.uint8)


@dataclass
class PoseAt:
    """Pose at the requested times: position [n, 3] m ENU, attitude [n, 4] body FLU -> ENU (w, x, y, z),
    position quality [n] (flags codes), ok [n] (both position and attitude bracketed without a gap)."""

    pos_enu: np.ndarray
    q_body_to_enu: np.ndarray
    quality: np.ndarray
    ok: np.ndarray


class _Samples:
    """Growing arrays of time-stamped rows (appends amortised; times must not go back)."""

    def __init__(self, width: int) -> None:
        self.t = np.zeros(256)
        self.x = np.zeros((256, width))
        self.n = 0
        self.rejected = 0

    def add(self, t: float, row: np.ndarray) -> bool:
        if not np.isfinite(t) or not np.all(np.isfinite(row)) or (self.n and t <= self.t[self.n - 1]):
            self.rejected += 1
            return False
        if self.n == self.t.size:
            self.t = np.concatenate([self.t, np.zeros(self.n)])
            self.x = np.concatenate([self.x, np.zeros_like(self.x)])
        self.t[self.n] = t
        self.x[self.n] = row
        self.n += 1
        return True

    def bracket_ok(self, t: np.ndarray, max_gap_s: float) -> np.ndarray:
        """True where t lies inside the samples and its two neighbours are at most max_gap_s apart."""
        ts = self.t[:self.n]
        if self.n < 2:
            return np.zeros(t.shape, dtype=bool)
        i = np.searchsorted(ts, t, side="right") - 1
        inside = (i >= 0) & (t <= ts[-1])
        ic = np.clip(i, 0, self.n - 2)
        return inside & (ts[ic + 1] - ts[ic] <= max_gap_s)


class PoseTrack:
    """Telemetry pose samples (feed with add_position / add_attitude / add_fix) and their interpolation."""

    def __init__(self, *, max_gap_s: float = 0.5) -> None:
        """max_gap_s [s]: the longest telemetry gap a pose is interpolated across (10 Hz streams: 0.1 s)."""
        self.max_gap_s = float(max_gap_s)
        self._pos = _Samples(6)
        self._att = _Samples(4)
        self._fix = _Samples(1)

    @property
    def rejected(self) -> int:
        """Samples refused (non-finite, or not later than the previous one: a reordered or repeated message)."""
        return self._pos.rejected + self._att.rejected + self._fix.rejected

    def add_position(self, t: float, pos_enu: np.ndarray, vel_enu: np.ndarray) -> bool:
        """One position [m ENU] and velocity [m/s ENU] at vehicle time t [s]."""
        return self._pos.add(t, np.concatenate([pos_enu, vel_enu]))

    def add_attitude(self, t: float, q_body_to_enu: np.ndarray) -> bool:
        """One attitude (body FLU -> ENU, w, x, y, z) at vehicle time t [s]."""
        q = np.asarray(q_body_to_enu, dtype=np.float64)
        n = float(np.linalg.norm(q))
        return self._att.add(t, q / n if n > 0 else q * np.nan)

    def add_fix(self, t: float, fix_type: int) -> bool:
        """A GPS_RAW_INT fix type at vehicle time t [s]."""
        return self._fix.add(t, np.array([float(fix_type)]))

    def at(self, t: np.ndarray) -> PoseAt:
        """The pose at vehicle times t [s] (NaN and ok False where there is none)."""
        t = np.asarray(t, dtype=np.float64).ravel()
        n = t.size
        p, a, fx = self._pos, self._att, self._fix
        ok_p = p.bracket_ok(t, self.max_gap_s)
        ok_a = a.bracket_ok(t, self.max_gap_s)
        pos = np.full((n, 3), np.nan)
        q = np.full((n, 4), np.nan)
        if ok_p.any():
            ts, x = p.t[:p.n], p.x[:p.n]
            pos[ok_p] = interp_hermite(ts, x[:, 0:3], x[:, 3:6], t[ok_p])
        if ok_a.any():
            q[ok_a] = interp_quat(a.t[:a.n], a.x[:a.n], t[ok_a])
        quality = np.full(n, F.POS_NONE, dtype=np.uint8)
        if fx.n:
            i = np.searchsorted(fx.t[:fx.n], t, side="right") - 1
            has = i >= 0
            quality[has] = fix_quality(fx.x[:fx.n, 0][i[has]])
        return PoseAt(pos, q, quality, ok_p & ok_a)
