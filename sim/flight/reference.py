"""Reference path of the survey flight from a `SurveyPlan` (local ENU, metres, seconds).

The vehicle starts hovering at the planned height above ground before the first sweep, accelerates into it,
flies each sweep at the plan's constant speed, turns between consecutive sweeps on a smooth minimum-jerk curve
(quintic per axis, position / velocity / acceleration continuous, acceleration bounded), and after the last
sweep decelerates to a hover. The height reference is the plan's height above the *ground* throughout (terrain
following from the rangefinder); this module gives the horizontal path and its timing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.plan.heading import DEFAULT_HEADING, Heading, check_heading
from sim.plan.survey_plan import SurveyPlan


def quintic_coeffs(p0: float, v0: float, p1: float, v1: float, duration: float) -> np.ndarray:
    """Coefficients c0..c5 of the quintic with p, v given and zero acceleration at t = 0 and t = duration."""
    T = duration
    if T <= 0:
        raise ValueError(f"quintic duration must be > 0, got {T}")
    a = np.array([[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]])
    b = np.array([p1 - p0 - v0 * T, v1 - v0, 0.0])
    c3, c4, c5 = np.linalg.solve(a, b)
    return np.array([p0, v0, 0.0, c3, c4, c5])


def _quintic_eval(c: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p = c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))))
    v = c[1] + t * (2 * c[2] + t * (3 * c[3] + t * (4 * c[4] + t * 5 * c[5])))
    a = 2 * c[2] + t * (6 * c[3] + t * (12 * c[4] + t * 20 * c[5]))
    return p, v, a


@dataclass(frozen=True)
class Segment:
    """One piece of the reference: a constant-velocity sweep line or a quintic transition."""

    t0: float  # start time [s]
    duration: float  # [s]
    kind: str  # "line" | "quintic"
    cx: np.ndarray  # [6] quintic coefficients for x (a line is a quintic with c2..c5 = 0)
    cy: np.ndarray  # [6] quintic coefficients for y
    cyaw: np.ndarray  # [6] quintic coefficients for the heading [rad]
    sweep: int = -1  # sweep index while on a sweep line, else -1
    direction: int = 0  # +1 / -1 on a sweep line, else 0


@dataclass(frozen=True)
class ReferenceSamples:
    """The reference sampled at a fixed rate."""

    t: np.ndarray  # [N] s
    pos: np.ndarray  # [N, 2] horizontal ENU (x, y) [m]
    vel: np.ndarray  # [N, 2] [m/s]
    acc: np.ndarray  # [N, 2] [m/s^2]
    yaw: np.ndarray  # [N] heading of body x from ENU x, counter-clockwise [rad]
    yaw_rate: np.ndarray  # [N] [rad/s]
    yaw_acc: np.ndarray  # [N] [rad/s^2]
    sweep: np.ndarray  # [N] int32, -1 off sweep
    direction: np.ndarray  # [N] int8, 0 off sweep


@dataclass(frozen=True)
class ReferencePath:
    """The whole reference: segments in time order and the plan's height AGL."""

    segments: tuple[Segment, ...]
    height_agl: float  # [m]
    speed: float  # along-track speed on the sweeps [m/s]
    heading: Heading  # "fixed" or "nose-forward" (turns 180 deg between sweeps), sim.plan.heading

    @property
    def duration(self) -> float:
        """Total duration [s]."""
        s = self.segments[-1]
        return s.t0 + s.duration

    def sample(self, t: np.ndarray) -> ReferenceSamples:
        """Reference at times t [s] (clamped to the path's duration)."""
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, self.duration)
        starts = np.array([s.t0 for s in self.segments])
        idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.segments) - 1)
        pos = np.zeros((t.size, 2))
        vel = np.zeros((t.size, 2))
        acc = np.zeros((t.size, 2))
        yaw = np.zeros(t.size)
        yaw_rate = np.zeros(t.size)
        yaw_acc = np.zeros(t.size)
        sweep = np.full(t.size, -1, dtype=np.int32)
        direction = np.zeros(t.size, dtype=np.int8)
        for k, seg in enumerate(self.segments):
            m = idx == k
            if not m.any():
                continue
            tl = np.minimum(t[m] - seg.t0, seg.duration)
            for axis, c in ((0, seg.cx), (1, seg.cy)):
                p, v, a = _quintic_eval(c, tl)
                pos[m, axis], vel[m, axis], acc[m, axis] = p, v, a
            yaw[m], yaw_rate[m], yaw_acc[m] = _quintic_eval(seg.cyaw, tl)
            sweep[m] = seg.sweep
            direction[m] = seg.direction
        return ReferenceSamples(t, pos, vel, acc, yaw, yaw_rate, yaw_acc, sweep, direction)

    def sample_rate(self, rate_hz: float) -> ReferenceSamples:
        """Reference at a fixed rate [Hz] from 0 to the end."""
        if rate_hz <= 0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        n = int(math.floor(self.duration * rate_hz + 1e-9)) + 1
        return self.sample(np.arange(n) / rate_hz)

    def sweep_intervals(self) -> list[tuple[int, int, float, float]]:
        """(sweep index, direction, t_start, t_end) of every sweep line [s]."""
        return [(s.sweep, s.direction, s.t0, s.t0 + s.duration) for s in self.segments if s.kind == "line"]


def transition_duration(p0: np.ndarray, v0: np.ndarray, p1: np.ndarray, v1: np.ndarray, accel_max: float,
                        t_min: float = 0.5, t_max: float = 120.0) -> float:
    """Shortest quintic duration [s] (on a 2 % grid) whose peak acceleration on both axes is <= accel_max."""
    ts = np.linspace(0.0, 1.0, 101)
    T = t_min
    while T < t_max:
        peak = 0.0
        for axis in range(2):
            c = quintic_coeffs(p0[axis], v0[axis], p1[axis], v1[axis], T)
            peak = max(peak, float(np.max(np.abs(_quintic_eval(c, ts * T)[2]))))
        if peak <= accel_max:
            return T
        T *= 1.02
    raise ValueError(f"no transition within {t_max} s keeps the acceleration below {accel_max} m/s^2")


def _const(c: float) -> np.ndarray:
    return np.array([c, 0.0, 0.0, 0.0, 0.0, 0.0])


def sweep_heading(direction: int, heading: Heading) -> float:
    """Heading [rad] on a sweep: nose along the flight direction (+y: pi/2, -y: -pi/2) or fixed at pi/2."""
    if heading == "fixed":
        return math.pi / 2
    return math.pi / 2 if direction > 0 else -math.pi / 2


def build_reference(plan: SurveyPlan, *, accel_max: float = 0.5, hold_start: float = 3.0,
                    hold_end: float = 1.0, heading: Heading = DEFAULT_HEADING,
                    yaw_rate_max: float = 1.0) -> ReferencePath:
    """Reference path flying every sweep of `plan` in order (accel_max [m/s^2], holds [s], yaw rate [rad/s]).

    heading "nose-forward" flies every sweep nose first (the vehicle turns 180 deg in each turn, through the
    heading of the across-track step, on a minimum-jerk yaw profile whose peak rate is <= yaw_rate_max; the
    turn lasts the longer of the position and the yaw transition); "fixed" (the default) keeps the nose towards +y.
    """
    if not plan.sweeps:
        raise ValueError("SurveyPlan has no sweeps")
    if plan.speed <= 0 or plan.height_agl <= 0:
        raise ValueError(f"plan speed and height_agl must be > 0, got {plan.speed}, {plan.height_agl}")
    if accel_max <= 0 or yaw_rate_max <= 0:
        raise ValueError(f"accel_max and yaw_rate_max must be > 0, got {accel_max}, {yaw_rate_max}")
    check_heading(heading)
    v = plan.speed
    segs: list[Segment] = []
    t = 0.0

    def add_quintic(p0, v0, p1, v1, yaw0, yaw1):
        nonlocal t
        p0, v0, p1, v1 = (np.asarray(a, dtype=np.float64) for a in (p0, v0, p1, v1))
        T = transition_duration(p0, v0, p1, v1, accel_max)
        T = max(T, 1.875 * abs(yaw1 - yaw0) / yaw_rate_max)  # min-jerk peak rate = 1.875 dpsi / T
        segs.append(Segment(t, T, "quintic", quintic_coeffs(p0[0], v0[0], p1[0], v1[0], T),
                            quintic_coeffs(p0[1], v0[1], p1[1], v1[1], T), quintic_coeffs(yaw0, 0.0, yaw1, 0.0, T)))
        t += T

    first = plan.sweeps[0]
    run_up = v * v / accel_max  # distance to reach speed at the quintic's peak acceleration (~1.9 v^2 / 2a)
    start = (first.x, first.y_start - first.direction * run_up)
    yaw = sweep_heading(first.direction, heading)
    segs.append(Segment(0.0, hold_start, "quintic", _const(start[0]), _const(start[1]), _const(yaw)))
    t = hold_start
    prev_end = None
    prev_vel = None
    prev_x = first.x
    for sw in plan.sweeps:
        if sw.length <= 0:
            raise ValueError(f"sweep {sw.index} has zero length")
        vy = sw.direction * v
        p_start = (sw.x, sw.y_start)
        yaw_next = sweep_heading(sw.direction, heading)
        if prev_end is None:
            add_quintic(start, (0.0, 0.0), p_start, (0.0, vy), yaw, yaw)
        else:
            d = (yaw_next - yaw + math.pi) % (2 * math.pi) - math.pi  # shortest turn ...
            if abs(abs(d) - math.pi) < 1e-9:  # ... or, for a reversal, through the across-track step
                mid = 0.0 if sw.x >= prev_x else math.pi
                d = math.copysign(math.pi, ((mid - yaw + math.pi) % (2 * math.pi) - math.pi))
            add_quintic(prev_end, prev_vel, p_start, (0.0, vy), yaw, yaw + d)
            yaw = yaw + d
        T = sw.length / v
        segs.append(Segment(t, T, "line", _const(sw.x), np.array([sw.y_start, vy, 0, 0, 0, 0.0]), _const(yaw),
                            sweep=sw.index, direction=sw.direction))
        t += T
        prev_end, prev_vel, prev_x = (sw.x, sw.y_end), (0.0, vy), sw.x
    last = plan.sweeps[-1]
    stop = (last.x, last.y_end + last.direction * run_up)
    add_quintic(prev_end, prev_vel, stop, (0.0, 0.0), yaw, yaw)
    segs.append(Segment(t, hold_end, "quintic", _const(stop[0]), _const(stop[1]), _const(yaw)))
    return ReferencePath(tuple(segs), plan.height_agl, v, heading)
