"""Kinematic checks of sim.flight.guidance without MuJoCo: the estimate follows the reference exactly (perfect
tracking), and the reference rows are checked against the configured limits by finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.flight.guidance import Guidance, GuidanceConfig, Leg, VehicleEstimate

DT = 0.01
TOL = 1e-9


class Loop:
    """Guidance closed by a perfect-tracking estimate (never below the standing height: ground contact)."""

    def __init__(self, g: Guidance, offset: tuple[float, float] = (0.0, 0.0)) -> None:
        self.g, self.t, self.offset = g, 0.0, np.array(offset, dtype=float)
        self.rows: list[np.ndarray] = []
        self.modes: list[str] = []
        self.est = VehicleEstimate(float(g._xy.pos[0]), float(g._xy.pos[1]), g.config.ground_agl, 0.0, g._yaw)

    def step(self) -> np.ndarray:
        row = self.g.update(self.t, DT, self.est).copy()
        h = max(float(row[6]), self.g.config.ground_agl)
        vz = (h - self.est.h_agl) / DT
        self.est = VehicleEstimate(float(row[0] + self.offset[0]), float(row[1] + self.offset[1]), h, vz,
                                   float(row[7]))
        self.rows.append(row)
        self.modes.append(self.g.mode)
        self.t += DT
        return row

    def run(self, seconds: float, until=None) -> None:
        """Step for `seconds` [s] of simulation or until until(loop) is true."""
        for _ in range(int(round(seconds / DT))):
            self.step()
            if until is not None and until(self):
                return

    def array(self) -> np.ndarray:
        return np.array(self.rows)


def _flying(h: float = 2.0, config: GuidanceConfig | None = None, yaw0: float = 0.0) -> Loop:
    """A loop whose vehicle has taken off to h [m] at the origin and holds there."""
    g = Guidance(0.0, 0.0, yaw0, config)
    g.takeoff(h)
    lp = Loop(g)
    lp.run(30.0, until=lambda lp: lp.g.mode == "HOLD")
    assert g.mode == "HOLD"
    return lp


def _check_limits(rows: np.ndarray, c: GuidanceConfig, speed: float) -> None:
    """Speed and acceleration of the reference rows within the limits (finite differences)."""
    xy, h = rows[:, 0:2], rows[:, 6]
    v = np.diff(xy, axis=0) / DT
    assert np.max(np.linalg.norm(v, axis=1)) <= speed + 1e-6
    assert np.allclose(v, rows[1:, 2:4], atol=1e-9)  # the velocity column is the position's rate
    a = np.diff(rows[:, 2:4], axis=0) / DT
    assert np.max(np.linalg.norm(a, axis=1)) <= c.accel_max + 1e-6
    assert np.allclose(a, rows[1:, 4:6], atol=1e-9)  # and the acceleration column the velocity's
    vz = np.diff(h) / DT
    assert np.max(vz) <= c.climb_speed + 1e-6
    assert np.min(vz) >= -max(c.descent_speed, c.climb_speed) - 1e-6
    az = np.diff(vz) / DT
    assert np.max(np.abs(az)) <= c.accel_z + 1e-6


def test_limits_over_a_mission():
    c = GuidanceConfig()
    lp = _flying(1.5, c)
    g = lp.g
    legs = [Leg("waypoint", 4.0, 0.0, 2.0, seq=1), Leg("waypoint", 4.0, 3.0, 1.0, seq=2),
            Leg("waypoint", -2.0, -1.0, 3.0, seq=3), Leg("waypoint", 0.0, 0.0, 1.5, seq=4)]
    g.set_mission(legs)
    g.start_mission(0)
    lp.run(120.0, until=lambda lp: lp.g.mode == "HOLD")
    assert g.mode == "HOLD" and g.pop_reached() == [1, 2, 3, 4]
    _check_limits(lp.array(), c, c.cruise_speed)


def test_descent_rate_limit_outside_land():
    """A waypoint below the vehicle is approached at the descent speed, not the (faster) climb speed."""
    c = GuidanceConfig(climb_speed=1.0, descent_speed=0.3, accel_z=2.0)
    lp = _flying(4.0, c)
    n0 = len(lp.rows)
    lp.g.goto(0.0, 0.0, 0.5)
    lp.run(30.0)
    vz = np.diff(lp.array()[n0 - 1:, 6]) / DT
    assert np.min(vz) >= -c.descent_speed - 1e-6
    assert lp.rows[-1][6] == pytest.approx(0.5, abs=1e-6)


def test_waypoint_advances_only_inside_acceptance_radius():
    # the vehicle sits 0.4 m east of the reference: a 0.3 m radius is never met, a 0.5 m radius is
    for radius, reached in ((0.3, False), (0.5, True)):
        lp = _flying(1.0)
        g = lp.g
        g.set_mission([Leg("waypoint", 3.0, 0.0, 1.0, radius, seq=1), Leg("waypoint", 3.0, 3.0, 1.0, seq=2)])
        g.start_mission(0)
        lp.offset[:] = (0.4, 0.0)
        lp.run(40.0)
        seqs = g.pop_reached()
        assert (1 in seqs) is reached, (radius, seqs)
        if not reached:
            assert g.current == 0 and g.target[0:2] == (3.0, 0.0)


def test_waypoint_advances_only_at_height():
    g = Guidance(0.0, 0.0, 0.0, GuidanceConfig(alt_tolerance=0.15))
    g.set_mission([Leg("takeoff", h_agl=1.0, seq=0), Leg("waypoint", 1.0, 0.0, 3.0, 2.0, seq=1)])
    g.start_mission(0)
    lp = Loop(g)
    seen = []

    def at_wp(lp: Loop) -> bool:
        r = lp.g.pop_reached()
        seen.extend(r)
        if 1 in r:
            seen.append(("h", lp.est.h_agl))
        return 1 in r

    lp.run(30.0, until=at_wp)
    assert seen[:2] == [0, 1] and abs(seen[2][1] - 3.0) <= 0.15
    # within the radius horizontally long before it is at height: it was not reached then
    k = next(i for i, r in enumerate(lp.rows) if math.hypot(r[0] - 1.0, r[1]) <= 2.0 and lp.modes[i] == "MISSION"
             and r[6] < 2.5)
    assert k < len(lp.rows) - 10


def test_do_change_speed():
    c = GuidanceConfig(cruise_speed=1.0, accel_max=1.0)
    lp = _flying(1.0, c)
    n0 = len(lp.rows)
    lp.g.set_mission([Leg("speed", speed=2.5, seq=1), Leg("waypoint", 20.0, 0.0, 1.0, seq=2),
                      Leg("speed", speed=0.5, seq=3), Leg("waypoint", 20.0, 5.0, 1.0, seq=4)])
    lp.g.start_mission(0)
    assert lp.g.speed == 2.5 and lp.g.pop_reached() == [1]  # a speed leg is done at once
    lp.run(60.0, until=lambda lp: lp.g.current >= 3)
    v1 = np.linalg.norm(lp.array()[n0:, 2:4], axis=1)
    assert np.max(v1) == pytest.approx(2.5, abs=1e-6)
    n1 = len(lp.rows)
    assert lp.g.speed == 0.5
    lp.run(60.0, until=lambda lp: lp.g.mode == "HOLD")
    v2 = np.linalg.norm(lp.array()[n1 + 300:, 2:4], axis=1)  # after slowing down at the acceleration limit
    assert np.max(v2) <= 0.5 + 1e-6 and np.max(v2) == pytest.approx(0.5, abs=1e-6)
    assert lp.g.pop_reached() == [2, 3, 4]


def test_takeoff_to_commanded_height():
    c = GuidanceConfig()
    for h in (1.2, 4.0):
        g = Guidance(1.0, -2.0, 0.0, c)
        g.takeoff(h)
        assert not g.landed and g.mode == "TAKEOFF"
        lp = Loop(g)
        lp.run(30.0, until=lambda lp: lp.g.mode == "HOLD")
        assert g.mode == "HOLD"
        r = lp.array()
        assert r[-1, 6] == pytest.approx(h, abs=1e-3) and np.max(r[:, 6]) <= h + 1e-9  # no overshoot
        assert np.allclose(r[:, 0:2], [1.0, -2.0])  # straight up
        _check_limits(r, c, c.cruise_speed)
    g = Guidance(0.0, 0.0, 0.0, c)
    g.takeoff(None)
    assert g.target[2] == c.takeoff_agl


def test_land_descends_at_rate_and_reports_landed():
    c = GuidanceConfig(descent_speed=0.4)
    lp = _flying(3.0, c)
    n0 = len(lp.rows)
    lp.g.land()
    assert not lp.g.landed
    lp.run(30.0, until=lambda lp: lp.g.landed)
    assert lp.g.landed and lp.g.mode == "LAND"
    h = lp.array()[n0 - 1:, 6]
    vz = np.diff(h) / DT
    assert np.min(vz) == pytest.approx(-c.descent_speed, abs=1e-6)
    assert lp.est.h_agl == pytest.approx(c.ground_agl)
    # time to land: the descent at 0.4 m/s plus ramps and the landed_time confirmation
    t_land = (len(lp.rows) - n0) * DT
    assert (3.0 - c.ground_agl) / c.descent_speed < t_land < (3.0 - c.ground_agl) / c.descent_speed + 4.0


def test_rtl_returns_home_and_lands():
    c = GuidanceConfig(rtl_agl=4.0, cruise_speed=2.0, accel_max=1.0)
    g = Guidance(1.0, 2.0, 0.0, c)
    g.takeoff(2.0)
    lp = Loop(g)
    lp.run(30.0, until=lambda lp: lp.g.mode == "HOLD")
    g.goto(8.0, -3.0)
    lp.run(30.0, until=lambda lp: math.hypot(lp.est.x - 8.0, lp.est.y + 3.0) < 1e-3)
    n0 = len(lp.rows)
    g.rtl()
    lp.run(60.0, until=lambda lp: lp.g.landed)
    assert g.landed
    r = lp.array()[n0:]
    assert r[-1, 0] == pytest.approx(1.0, abs=1e-3) and r[-1, 1] == pytest.approx(2.0, abs=1e-3)
    # climbs to the return height before moving, then flies there, then descends over home
    d_home = np.linalg.norm(r[:, 0:2] - [1.0, 2.0], axis=1)
    k_move = np.argmax(d_home < d_home[0] - 1e-3)
    assert r[k_move, 6] == pytest.approx(4.0, abs=1e-3)
    k_home = np.argmax(np.linalg.norm(r[:, 0:2] - [1.0, 2.0], axis=1) < 1e-3)
    assert k_move < k_home and np.all(r[k_move:k_home, 6] >= 4.0 - 1e-3)
    _check_limits(r, c, c.cruise_speed)


def test_rtl_keeps_a_higher_altitude():
    c = GuidanceConfig(rtl_agl=2.0)
    lp = _flying(3.0, c)
    lp.g.goto(2.0, 0.0)
    lp.run(20.0, until=lambda lp: lp.est.x > 1.999)
    lp.g.rtl()
    lp.run(60.0, until=lambda lp: lp.g.mode == "LAND")
    assert lp.g.mode == "LAND" and np.min(lp.array()[-500:-1, 6]) >= 3.0 - 1e-3


def test_hold_stops_at_stop_point_without_overshoot():
    c = GuidanceConfig(cruise_speed=2.0, accel_max=0.8)
    lp = _flying(2.0, c)
    lp.g.goto(30.0, 0.0)
    lp.run(20.0, until=lambda lp: abs(lp.rows[-1][2] - 2.0) < 1e-9)
    x0 = lp.rows[-1][0]
    lp.g.hold()
    stop = lp.g.target[0]
    assert stop == pytest.approx(x0 + 2.0 ** 2 / (2 * 0.8))
    n0 = len(lp.rows)
    lp.run(10.0)
    x = lp.array()[n0:, 0]
    # monotonic (never turns back) and no overshoot beyond rounding of the last step (it was v dt / 2 = 1 cm)
    assert np.all(np.diff(x) >= -1e-4)
    assert np.max(x) <= stop + 1e-4 and x[-1] == pytest.approx(stop, abs=1e-6)
    a = np.diff(lp.array()[n0 - 1:, 2]) / DT
    assert np.min(a) >= -c.accel_max - 1e-6


def test_hold_while_climbing_does_not_overshoot_vertically():
    c = GuidanceConfig(climb_speed=1.0, accel_z=0.5)
    g = Guidance(0.0, 0.0, 0.0, c)
    g.takeoff(10.0)
    lp = Loop(g)
    lp.run(10.0, until=lambda lp: lp.rows[-1][6] > 4.0 and abs(lp.g._h.vel[0] - 1.0) < 1e-9)
    h0 = lp.rows[-1][6]
    g.hold()
    stop = g.target[2]
    assert stop == pytest.approx(h0 + 1.0 / (2 * 0.5), abs=1e-6)
    n0 = len(lp.rows)
    lp.run(10.0)
    h = lp.array()[n0:, 6]
    assert np.all(np.diff(h) >= -1e-4) and np.max(h) <= stop + 1e-4 and h[-1] == pytest.approx(stop, abs=1e-6)


def test_yaw_rate_limited_and_wraps():
    c = GuidanceConfig(yaw_rate_max=0.5)
    lp = _flying(1.0, c, yaw0=3.0)
    n0 = len(lp.rows)
    lp.g.goto(0.0, 0.0, None, -3.0)  # shortest way: +0.283 rad across +pi
    lp.run(5.0)
    r = lp.array()[n0 - 1:]
    yaw = r[:, 7]
    assert np.all((yaw >= -math.pi) & (yaw < math.pi))
    dyaw = np.angle(np.exp(1j * np.diff(yaw)))
    assert np.all(dyaw >= -1e-12) and np.max(dyaw) / DT <= c.yaw_rate_max + 1e-9
    assert np.allclose(dyaw / DT, r[1:, 8], atol=1e-9)  # yaw_rate column = the yaw's rate
    assert abs(np.angle(np.exp(1j * (yaw[-1] + 3.0)))) < 1e-6
    assert np.max(yaw) > 3.1 and np.min(yaw[-10:]) < -2.9  # it went across +pi, not the long way
    # back the other way and a big turn: 3 rad at most 0.5 rad/s takes at least 6 s, clockwise across -pi
    lp.g.goto(0.0, 0.0, None, 3.0)
    lp.run(5.0)
    n1 = len(lp.rows)
    lp.g.goto(0.0, 0.0, None, 0.0)
    lp.run(12.0)
    yaw = lp.array()[n1 - 1:, 7]
    dyaw = np.angle(np.exp(1j * np.diff(yaw)))
    assert np.all(dyaw <= 1e-12) and np.min(dyaw) / DT >= -c.yaw_rate_max - 1e-9
    k = np.argmax(np.abs(yaw) < 1e-6)
    assert k * DT >= 3.0 / 0.5 - 1e-6 and abs(yaw[-1]) < 1e-6


def test_pop_reached_order():
    g = Guidance(0.0, 0.0, 0.0)
    g.set_mission([Leg("takeoff", h_agl=1.0, seq=0), Leg("speed", speed=1.5, seq=1),
                   Leg("waypoint", 1.0, 0.0, 1.0, seq=2), Leg("speed", speed=0.8, seq=3),
                   Leg("loiter", 1.0, 1.0, 1.0, hold_s=1.0, seq=4), Leg("land", seq=5)])
    g.start_mission(0)
    lp = Loop(g)
    got = []

    def collect(lp: Loop) -> bool:
        got.extend(lp.g.pop_reached())
        return lp.g.landed

    lp.run(60.0, until=collect)
    got.extend(g.pop_reached())
    assert got == [0, 1, 2, 3, 4, 5]
    assert g.pop_reached() == []


def test_loiter_hold_time():
    g = Guidance(0.0, 0.0, 0.0)
    g.set_mission([Leg("takeoff", h_agl=1.0, seq=0), Leg("loiter", 0.0, 0.0, 1.0, hold_s=2.0, seq=1),
                   Leg("waypoint", 1.0, 0.0, 1.0, seq=2)])
    g.start_mission(0)
    lp = Loop(g)
    t_reached = {}

    def collect(lp: Loop) -> bool:
        for s in lp.g.pop_reached():
            t_reached[s] = lp.t
        return 1 in t_reached

    lp.run(30.0, until=collect)
    assert t_reached[1] - t_reached[0] == pytest.approx(2.0, abs=2 * DT)
