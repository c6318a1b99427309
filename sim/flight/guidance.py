"""Guidance: mission legs and commands -> one smooth FlightCore reference row (REF_COLUMNS) per control step.

Shared by the real-time twin (hil.twin) and, later, the offline runner. Everything is local ENU, SI units;
heights are above the ground (the core's vertical loop follows h_agl from its rangefinder estimate, so a
commanded height is flown as terrain following). The reference is a point mass chasing the active target with
its speed and acceleration limited (horizontal and vertical separately) and a braking profile (the exact
discrete one, about v <= sqrt(2 a d)), so it stops on the target without overshoot; yaw is rate and
acceleration limited the same way (shortest way round from where it can stop, wrapped to [-pi, pi)), with the
yaw rate and acceleration it used as feed-forward. A leg is done when the *vehicle* (its estimate) is within
the leg's acceptance radius horizontally and within `alt_tolerance` of its height, and the leg's hold time has
passed.

Modes: IDLE (on the ground), TAKEOFF, MISSION, HOLD (loiter at the current target), LAND, RTL (climb to the
return height, fly home, land). A LAND at a point (NAV_LAND with a position, a mission's land leg, RTL's last
phase) first flies there at the height it has (PX4: until within the acceptance radius), then descends
vertically; a LAND without a position descends at once where the vehicle stops. A LAND (or RTL) ends in
`landed` once the vehicle has stopped on the ground.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from sim.flight.flight_core import REF_COLUMNS

logger = logging.getLogger(__name__)

MODES = ("IDLE", "TAKEOFF", "MISSION", "HOLD", "LAND", "RTL")
LEG_KINDS = ("takeoff", "waypoint", "speed", "loiter", "land", "rtl")


@dataclass(frozen=True)
class Leg:
    """One mission step in local ENU: kind (LEG_KINDS), target x, y [m] (nan: where the vehicle is), height
    above ground h_agl [m] (nan: keep), acceptance radius [m] (nan: default), hold time [s] (inf: forever),
    yaw [rad, ENU, nan: keep], speed [m/s] (kind 'speed'; nan: no change); `seq` is the mission item number."""

    kind: str
    x: float = math.nan
    y: float = math.nan
    h_agl: float = math.nan
    acceptance_radius: float = math.nan
    hold_s: float = 0.0
    yaw: float = math.nan
    speed: float = math.nan
    seq: int = -1

    def __post_init__(self) -> None:
        if self.kind not in LEG_KINDS:
            raise ValueError(f"Leg.kind must be one of {LEG_KINDS}, got {self.kind!r}")


@dataclass
class GuidanceConfig:
    """Limits of the reference (m/s, m/s^2, rad/s, m, s)."""

    cruise_speed: float = 1.0  # horizontal speed until a DO_CHANGE_SPEED [m/s]
    accel_max: float = 0.5  # horizontal [m/s^2]
    climb_speed: float = 0.7  # [m/s]
    descent_speed: float = 0.5  # [m/s]
    accel_z: float = 0.5  # [m/s^2]
    yaw_rate_max: float = 0.5  # [rad/s]
    acceptance_radius: float = 0.3  # default (NAV_ACC_RAD) [m]
    alt_tolerance: float = 0.15  # vertical acceptance [m]
    takeoff_agl: float = 2.5  # NAV_TAKEOFF without an altitude [m]
    rtl_agl: float = 5.0  # return height above ground [m]
    ground_agl: float = 0.13  # height of the reference point above ground when the vehicle stands [m]
    land_overshoot: float = 0.15  # the land reference goes this far below ground contact [m]
    landed_speed: float = 0.08  # vertical speed below which a touched-down vehicle is landed [m/s]
    landed_time: float = 1.0  # ... for this long [s]
    yaw_acc_max: float = 1.0  # yaw acceleration [rad/s^2] (57 deg/s^2; PX4's MPC_YAWRAUTO_ACC is of this order)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.yaw_acc_max) and self.yaw_acc_max > 0):
            raise ValueError(f"GuidanceConfig.yaw_acc_max must be finite and > 0 [rad/s^2], "
                             f"got {self.yaw_acc_max}")


@dataclass
class VehicleEstimate:
    """What guidance needs of the vehicle: estimated x, y [m ENU], height above ground [m], vertical speed
    [m/s], yaw [rad ENU]."""

    x: float
    y: float
    h_agl: float
    vz: float
    yaw: float


def _wrap(a: float) -> float:
    """Angle a [rad] wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _braking_speed(dist: float, a_max: float, dt: float) -> float:
    """Largest speed [units/s] for this step from which steps braking by a_max dt each still stop within dist
    [units] (semi-implicit Euler: the step moves s dt). The shortest stop from s = m h + r (h = a_max dt,
    0 <= r < h) covers D(s) = dt ((m + 1) r + h m (m + 1) / 2); this inverts that exactly (the continuous
    sqrt(2 a dist) lags by a dt and overshoots by ~ s dt/2; s^2/(2a) + s dt/2 is exact only at s = m h)."""
    h = a_max * dt
    if dist <= 0.0:
        return 0.0
    q = dist / (dt * h)  # stopping distance of s = m h is dt h m (m + 1) / 2
    m = max(int((math.sqrt(1.0 + 8.0 * q) - 1.0) * 0.5), 0)
    if m * (m + 1) > 2.0 * q:  # rounding of the square root
        m -= 1
    elif (m + 1) * (m + 2) <= 2.0 * q:
        m += 1
    r = (dist / dt - h * m * (m + 1) * 0.5) / (m + 1)
    return m * h + min(max(r, 0.0), h)


@dataclass
class _Axis:
    """Rate/acceleration-limited chase of a scalar or 2-vector target."""

    pos: np.ndarray
    vel: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def step(self, target: np.ndarray, v_max: float, a_max: float, dt: float) -> np.ndarray:
        """Advance dt [s] toward target; returns the acceleration used [units/s^2]."""
        d = target - self.pos
        dist = float(np.linalg.norm(d))
        if dist < 1e-9:
            v_des = np.zeros_like(self.vel)
        else:
            s = min(v_max, _braking_speed(dist, a_max, dt), dist / dt)
            v_des = d / dist * s
        dv = v_des - self.vel
        n = float(np.linalg.norm(dv))
        if n > a_max * dt:
            dv *= a_max * dt / n
        acc = dv / dt
        self.vel = self.vel + dv
        self.pos = self.pos + self.vel * dt
        return acc


def _chase(pos: float, vel: float, target: float, v_max: float, a_max: float,
           dt: float) -> tuple[float, float, float]:
    """One dt [s] step of a scalar (e.g. unwrapped yaw [rad]) toward target, |vel| <= v_max, |acc| <= a_max,
    braking so it stops on target; returns (pos, vel, acc used) in units, units/s, units/s^2 (as _Axis.step)."""
    d = target - pos
    dist = abs(d)
    v_des = 0.0 if dist < 1e-12 else math.copysign(min(v_max, _braking_speed(dist, a_max, dt), dist / dt), d)
    dv = min(max(v_des - vel, -a_max * dt), a_max * dt)
    vel += dv
    return pos + vel * dt, vel, dv / dt


class Guidance:
    """Mission and command guidance producing the core's reference rows; not thread safe (lock outside)."""

    def __init__(self, x0: float, y0: float, yaw0: float, config: GuidanceConfig | None = None) -> None:
        """Start IDLE on the ground at (x0, y0) [m ENU] heading yaw0 [rad ENU]."""
        self.config = config or GuidanceConfig()
        c = self.config
        self.home_xy = np.array([x0, y0], dtype=float)
        self.mode = "IDLE"
        self.speed = c.cruise_speed
        self.mission: list[Leg] = []
        self.current = 0  # index into mission
        self.reached: list[int] = []  # seq of legs reached since the last call to pop_reached
        self.landed = True
        self._xy = _Axis(np.array([x0, y0], dtype=float))
        self._h = _Axis(np.array([c.ground_agl]), np.zeros(1))
        self._yaw = float(yaw0)
        self._yaw_rate = 0.0
        self._target_xy = np.array([x0, y0], dtype=float)
        self._target_h = c.ground_agl
        self._target_yaw = float(yaw0)
        self._hold_until: float | None = None
        self._rtl_phase = ""
        self._land_phase = ""  # LAND: "approach" (fly to the land point at height) or "descend"
        self._land_radius = c.acceptance_radius  # [m] horizontal acceptance of the land point
        self._landed_for = 0.0
        self._t = 0.0
        self._row = np.zeros(len(REF_COLUMNS))

    # ----- commands (all in ENU / AGL)
    def set_mission(self, legs: list[Leg]) -> None:
        """Replace the mission (does not start it)."""
        self.mission = list(legs)
        self.current = min(self.current, max(len(self.mission) - 1, 0))

    def set_current(self, index: int) -> None:
        """Make mission leg `index` the next one flown."""
        if not 0 <= index < max(len(self.mission), 1):
            raise ValueError(f"mission index {index} out of range (mission of {len(self.mission)} legs)")
        self.current = index
        if self.mode == "MISSION":
            self._enter_leg()

    def start_mission(self, index: int | None = None) -> None:
        """Fly the mission from leg `index` (None: the current one); ValueError if there is none."""
        if not self.mission:
            raise ValueError("no mission to start")
        if index is not None:
            self.current = index
        if self.current >= len(self.mission):
            self.current = 0
        self.mode = "MISSION"
        self._enter_leg()

    def takeoff(self, h_agl: float | None = None) -> None:
        """Climb to h_agl [m] above ground over the current position, then hold."""
        h = self.config.takeoff_agl if h_agl is None or not math.isfinite(h_agl) or h_agl <= 0 else h_agl
        self.mode = "TAKEOFF"
        self.landed = False
        self._target_h = float(h)
        self._target_xy = self._xy.pos.copy()

    def hold(self) -> None:
        """Stop where the reference is (PX4 HOLD / LOITER)."""
        if self.mode == "IDLE":
            return
        self.mode = "HOLD"
        self._target_xy = self._stop_point()
        self._target_h = self._stop_h()

    def goto(self, x: float, y: float, h_agl: float | None = None, yaw: float | None = None) -> None:
        """Fly to (x, y) [m ENU] at h_agl [m] (None: keep) and hold there (DO_REPOSITION)."""
        if self.mode == "IDLE":
            raise ValueError("on the ground: take off first")
        self.mode = "HOLD"
        self._target_xy = np.array([x, y], dtype=float)
        if h_agl is not None and math.isfinite(h_agl):
            self._target_h = float(h_agl)
        if yaw is not None and math.isfinite(yaw):
            self._target_yaw = float(yaw)

    def land(self, x: float | None = None, y: float | None = None) -> None:
        """Land at (x, y) [m ENU]: fly there at the present height, then descend vertically (None or nan: descend
        at once where the vehicle stops)."""
        self._land(x, y, self.config.acceptance_radius)

    def _land(self, x: float | None, y: float | None, radius: float) -> None:
        """land() with the horizontal acceptance radius [m] of the land point."""
        if self.mode == "IDLE":
            return
        self.mode = "LAND"
        self._rtl_phase = ""
        if x is not None and y is not None and math.isfinite(x) and math.isfinite(y):
            self._target_xy = np.array([x, y], dtype=float)
            self._target_h = self._approach_h()
            self._land_phase = "approach"
            self._land_radius = radius
        else:
            self._target_xy = self._stop_point()
            self._land_phase = "descend"
        self._landed_for = 0.0

    def rtl(self) -> None:
        """Climb to the return height (or keep a higher one), fly home, land."""
        if self.mode == "IDLE":
            return
        self.mode = "RTL"
        self._rtl_phase = "climb"
        self._target_xy = self._stop_point()
        self._target_h = max(self.config.rtl_agl, self._stop_h())

    def disarmed(self) -> None:
        """Motors off on the ground: back to IDLE at the current reference."""
        self.mode = "IDLE"
        self.landed = True
        self._h.pos[:] = self.config.ground_agl
        self._h.vel[:] = 0.0
        self._xy.vel[:] = 0.0
        self._target_h = self.config.ground_agl
        self._yaw_rate = 0.0
        self._target_yaw = self._yaw  # no stale heading command on the next take-off

    def pop_reached(self) -> list[int]:
        """Sequence numbers of the legs reached since the last call."""
        r, self.reached = self.reached, []
        return r

    @property
    def target(self) -> tuple[float, float, float]:
        """The active target (x, y [m ENU], h_agl [m])."""
        return float(self._target_xy[0]), float(self._target_xy[1]), float(self._target_h)

    @property
    def land_phase(self) -> str:
        """In LAND: "approach" (flying to the land point at height) or "descend"; "" in other modes."""
        return self._land_phase if self.mode == "LAND" else ""

    @property
    def current_seq(self) -> int:
        """Mission item number of the current leg (-1 without a mission)."""
        if not self.mission:
            return -1
        return self.mission[min(self.current, len(self.mission) - 1)].seq

    # ----- internals
    def _stop_point(self) -> np.ndarray:
        """Where the horizontal reference stops braking at the acceleration limit [m ENU]."""
        v = self._xy.vel
        s = float(np.linalg.norm(v))
        if s < 1e-6:
            return self._xy.pos.copy()
        return self._xy.pos + v / s * (s * s / (2.0 * self.config.accel_max))

    def _stop_h(self) -> float:
        """Where the vertical reference stops braking at the vertical acceleration limit [m AGL]."""
        vz = float(self._h.vel[0])
        return float(self._h.pos[0]) + vz * abs(vz) / (2.0 * self.config.accel_z)

    def _approach_h(self) -> float:
        """Height [m AGL] of a land approach: the present target if the vertical reference is already braking
        onto it, else where it stops braking now (PX4 approaches the land point at the height it has)."""
        h, vz, t = float(self._h.pos[0]), float(self._h.vel[0]), self._target_h
        stop = self._stop_h()
        if (t - h) * vz >= 0.0 and abs(stop - h) >= abs(t - h):
            return t
        return stop

    def _enter_leg(self) -> None:
        """Set the targets of the current mission leg; legs without motion are done at once."""
        while self.current < len(self.mission):
            leg = self.mission[self.current]
            self._hold_until = None
            if leg.kind == "speed":
                if math.isfinite(leg.speed) and leg.speed > 0:
                    self.speed = float(leg.speed)
                self._leg_done(leg)
                continue
            if leg.kind == "land":
                self._land(leg.x, leg.y, self._leg_radius(leg))
                return
            if leg.kind == "rtl":
                self.rtl()
                return
            if leg.kind == "takeoff":
                self.landed = False
                self._target_xy = self._xy.pos.copy()
                self._target_h = leg.h_agl if math.isfinite(leg.h_agl) else self.config.takeoff_agl
            else:  # waypoint, loiter
                if math.isfinite(leg.x) and math.isfinite(leg.y):
                    self._target_xy = np.array([leg.x, leg.y], dtype=float)
                if math.isfinite(leg.h_agl):
                    self._target_h = float(leg.h_agl)
            if math.isfinite(leg.yaw):
                self._target_yaw = float(leg.yaw)
            return
        # mission finished without land/rtl: hold at the last target
        self.mode = "HOLD"

    def _leg_done(self, leg: Leg) -> None:
        self.reached.append(leg.seq)
        self.current += 1
        logger.debug("mission leg %d (%s) reached", leg.seq, leg.kind)

    def _leg_radius(self, leg: Leg) -> float:
        """The leg's acceptance radius, or the default [m]."""
        r = leg.acceptance_radius
        return r if math.isfinite(r) and r > 0 else self.config.acceptance_radius

    def _arrived_xy(self, est: VehicleEstimate, radius: float) -> bool:
        """Horizontal reference on the target and the vehicle within radius [m] of it."""
        dx = est.x - self._target_xy[0]
        dy = est.y - self._target_xy[1]
        return float(np.linalg.norm(self._xy.pos - self._target_xy)) < 1e-3 and math.hypot(dx, dy) <= radius

    def _arrived(self, est: VehicleEstimate, radius: float) -> bool:
        """_arrived_xy and, vertically, the reference on the target height and the vehicle within alt_tolerance."""
        return (self._arrived_xy(est, radius) and abs(float(self._h.pos[0]) - self._target_h) < 1e-3
                and abs(est.h_agl - self._target_h) <= max(self.config.alt_tolerance, 0.0))

    def _advance(self, est: VehicleEstimate) -> None:
        """Mode logic: leg completion, takeoff done, RTL phases, landing detection."""
        c = self.config
        if self.mode == "TAKEOFF" and self._arrived(est, c.acceptance_radius):
            self.mode = "HOLD"
        elif self.mode == "MISSION" and self.current < len(self.mission):
            leg = self.mission[self.current]
            if self._arrived(est, self._leg_radius(leg)):
                if self._hold_until is None:
                    self._hold_until = self._t + (leg.hold_s if leg.kind != "loiter" or leg.hold_s > 0
                                                  else math.inf)
                if self._t >= self._hold_until:
                    self._leg_done(leg)
                    self._enter_leg()
        elif self.mode == "RTL":
            if self._rtl_phase == "climb" and abs(est.h_agl - self._target_h) <= c.alt_tolerance \
                    and abs(float(self._h.pos[0]) - self._target_h) < 1e-3:
                self._rtl_phase = "return"
                self._target_xy = self.home_xy.copy()
            elif self._rtl_phase == "return" and self._arrived(est, c.acceptance_radius):
                self.land(*self.home_xy)
        if self.mode == "LAND":
            if self._land_phase == "approach" and self._arrived_xy(est, self._land_radius):
                self._land_phase = "descend"
                logger.debug("over the land point (%.2f, %.2f): descending", *self._target_xy)
            if self._land_phase != "approach":
                self._target_h = c.ground_agl - c.land_overshoot
            touching = est.h_agl <= c.ground_agl + 0.05 and abs(est.vz) <= c.landed_speed
            self._landed_for = self._landed_for + self._dt if touching else 0.0
            if self._landed_for >= c.landed_time and not self.landed:
                self.landed = True
                logger.info("landed at (%.2f, %.2f)", est.x, est.y)
                if self.mission and self.current < len(self.mission) and \
                        self.mission[self.current].kind in ("land", "rtl"):
                    self._leg_done(self.mission[self.current])

    def update(self, t: float, dt: float, est: VehicleEstimate) -> np.ndarray:
        """The reference row (REF_COLUMNS) for the control step at t [s] lasting dt [s] (a reused array)."""
        c = self.config
        self._t, self._dt = t, dt
        self._advance(est)
        row = self._row
        if self.mode == "IDLE":
            row[:] = 0.0
            row[0:2] = self._xy.pos
            row[6] = c.ground_agl - c.land_overshoot
            row[7] = self._yaw
            return row
        vz_max = c.climb_speed if self._target_h > self._h.pos[0] else c.descent_speed
        if self.mode == "LAND" and self._land_phase != "approach":
            vz_max = c.descent_speed
        self._h.step(np.array([self._target_h]), vz_max, c.accel_z, dt)
        acc = self._xy.step(self._target_xy, self.speed, c.accel_max, dt)
        # yaw: rate and acceleration limited, the shortest way round from where the yaw would stop braking now
        a_yaw = c.yaw_acc_max
        yaw_stop = self._yaw + self._yaw_rate * abs(self._yaw_rate) / (2.0 * a_yaw)
        target = yaw_stop + _wrap(self._target_yaw - yaw_stop)  # unwrapped, within pi of the stop
        yaw, rate, yaw_acc = _chase(self._yaw, self._yaw_rate, target, c.yaw_rate_max, a_yaw, dt)
        self._yaw = _wrap(yaw)
        self._yaw_rate = rate
        row[0:2] = self._xy.pos
        row[2:4] = self._xy.vel
        row[4:6] = acc
        row[6] = float(self._h.pos[0])
        row[7] = self._yaw
        row[8] = rate
        row[9] = yaw_acc
        return row
