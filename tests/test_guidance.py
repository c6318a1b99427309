"""Kinematic checks of sim.flight.guidance without MuJoCo: the estimate follows the reference exactly (perfect
tracking), and the reference rows are checked against the configured limits by finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.flight.guidance import Guidance, GuidanceConfig, Leg, VehicleEstimate, _braking_speed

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
    # monotonic (never turns back) and no overshoot (the exact discrete braking speed; sqrt(2 a d) overshot by
    # v dt / 2 = 1 cm): the stop lies within a dt-rounding of v^2/(2a)
    assert np.all(np.diff(x) >= -1e-12)
    assert np.max(x) <= stop + 1e-9 and x[-1] == pytest.approx(stop, abs=1e-6)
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


# ----- yaw acceleration limit


def _check_yaw(rows: np.ndarray, c: GuidanceConfig) -> np.ndarray:
    """Yaw rows wrapped, rate and acceleration within the limits and the feed-forward columns the yaw's rate and
    the rate's rate (finite differences); returns the unwrapped yaw [rad]."""
    yaw = rows[:, 7]
    assert np.all((yaw >= -math.pi) & (yaw < math.pi))
    rate = np.angle(np.exp(1j * np.diff(yaw))) / DT
    assert np.allclose(rate, rows[1:, 8], atol=1e-9)
    assert np.max(np.abs(rows[:, 8])) <= c.yaw_rate_max + 1e-9
    acc = np.diff(rows[:, 8]) / DT
    assert np.allclose(acc, rows[1:, 9], atol=1e-9)
    assert np.max(np.abs(acc)) <= c.yaw_acc_max + 1e-9
    return np.unwrap(yaw)


def _turn_time(theta: float, w: float, a: float) -> float:
    """Rest-to-rest time [s] of a turn by theta [rad] at most w [rad/s] and a [rad/s^2]: trapezoid or triangle."""
    return theta / w + w / a if theta >= w * w / a else 2.0 * math.sqrt(theta / a)


def test_yaw_acceleration_limited_on_a_half_turn():
    c = GuidanceConfig(yaw_rate_max=0.5, yaw_acc_max=1.0)
    lp = _flying(1.0, c, yaw0=0.0)
    n0 = len(lp.rows)
    lp.g.goto(0.0, 0.0, None, math.pi)  # exactly opposite: wrap(pi) = -pi, clockwise
    lp.run(10.0)
    r = lp.array()[n0 - 1:]
    y = _check_yaw(r, c)
    assert np.all(np.diff(y) <= 1e-12)  # one way, never turns back: no overshoot
    assert y[-1] == pytest.approx(-math.pi, abs=1e-9) and np.min(y) >= -math.pi - 1e-12
    # the rate ramps (it stepped to the limit in one control step before)
    assert abs(r[1, 8]) == pytest.approx(c.yaw_acc_max * DT, abs=1e-12)
    assert np.min(r[:, 8]) == pytest.approx(-c.yaw_rate_max, abs=1e-12)
    assert np.allclose(r[:, 0:2], 0.0) and np.allclose(r[:, 6], 1.0, atol=1e-3)  # a turn on the spot


@pytest.mark.parametrize("theta, w, a", [(math.pi, 0.5, 1.0), (1.0, 0.5, 1.0), (0.2, 0.5, 1.0),
                                         (0.25, 0.5, 1.0), (2.5, 1.0, 0.3)])
def test_yaw_turn_time_closed_form(theta, w, a):
    """Rest to rest: the time, the peak rate (w, or sqrt(theta a) for a triangle) and the final yaw."""
    c = GuidanceConfig(yaw_rate_max=w, yaw_acc_max=a)
    lp = _flying(1.0, c, yaw0=-0.5)
    n0 = len(lp.rows)
    lp.g.goto(0.0, 0.0, None, -0.5 + theta)  # theta = pi: wrap(pi) = -pi, clockwise
    lp.run(_turn_time(theta, w, a) + 2.0)
    r = lp.array()[n0 - 1:]
    sign = -1.0 if theta == math.pi else 1.0
    y = sign * (_check_yaw(r, c) + 0.5)  # turned angle, positive
    assert np.all(np.diff(y) >= -1e-12) and np.max(y) <= theta + 1e-12
    assert y[-1] == pytest.approx(theta, abs=1e-9)
    t_turn = np.argmax(np.abs(y - theta) < 1e-9) * DT
    assert t_turn == pytest.approx(_turn_time(theta, w, a), abs=2 * DT)  # semi-implicit Euler: about 1 dt early
    peak = w if theta >= w * w / a else math.sqrt(theta * a)
    assert np.max(sign * r[:, 8]) == pytest.approx(peak, abs=a * DT)
    assert r[-1, 8] == 0.0 and r[-1, 9] == 0.0


def test_yaw_reversal_mid_turn_is_smooth():
    """A new target behind a turning yaw: it brakes at the limit and turns back, rate continuous."""
    c = GuidanceConfig(yaw_rate_max=0.8, yaw_acc_max=0.5)
    lp = _flying(1.0, c, yaw0=0.0)
    n0 = len(lp.rows)
    lp.g.goto(0.0, 0.0, None, 2.5)
    lp.run(2.5)
    assert lp.rows[-1][8] > 0.5
    lp.g.goto(0.0, 0.0, None, 0.2)
    lp.run(12.0)
    r = lp.array()[n0 - 1:]
    y = _check_yaw(r, c)
    assert y[-1] == pytest.approx(0.2, abs=1e-9)
    k = np.argmax(y)  # where it turned back: no undershoot of 0.2 after that
    assert np.all(np.diff(y[k:]) <= 1e-12) and np.min(y[k:]) >= 0.2 - 1e-12


def test_yaw_shortest_way_from_where_it_stops():
    """At 1.5 rad turning +1 rad/s (braking at 0.5 rad/s^2 it stops 1 rad further, at 2.5), a target at -0.8
    is 2.3 rad behind the yaw but 2.98 rad ahead of where it stops: it keeps turning at full rate and brakes onto
    it, (2 pi - 0.8 - 1.5 - w^2/(2a)) / w + w/a = 4.98 s (choosing from the present yaw it starts braking to go
    back, flips on the way: 5.7 s)."""
    c = GuidanceConfig(yaw_rate_max=1.0, yaw_acc_max=0.5)
    lp = _flying(1.0, c, yaw0=0.0)
    lp.g.goto(0.0, 0.0, None, 2.9)
    lp.run(2.5)
    y0 = lp.rows[-1][7]
    assert lp.rows[-1][8] == pytest.approx(1.0) and y0 == pytest.approx(1.5, abs=0.01)
    n0 = len(lp.rows)
    lp.g.goto(0.0, 0.0, None, -0.8)
    lp.run(10.0)
    r = lp.array()[n0 - 1:]
    y = _check_yaw(r, c)
    assert np.all(np.diff(y) >= -1e-12) and y[-1] == pytest.approx(2.0 * math.pi - 0.8, abs=1e-9)
    t_expected = (2.0 * math.pi - 0.8 - y0 - 1.0 / (2 * 0.5)) / 1.0 + 1.0 / 0.5
    assert np.argmax(np.abs(y - y[-1]) < 1e-9) * DT == pytest.approx(t_expected, abs=2 * DT)


def test_braking_speed_is_the_exact_discrete_stop():
    """From the returned speed, braking by a dt per step covers exactly the distance (closed-form sum)."""
    for a, dt in ((0.5, 0.01), (1.0, 0.004), (3.0, 0.02)):
        h = a * dt
        for dist in (1e-7, 3e-4, 0.0123, 0.25, 1.0, 7.77):
            s = _braking_speed(dist, a, dt)
            m = math.floor(s / h + 1e-12)
            covered = dt * ((m + 1) * s - h * m * (m + 1) / 2)  # s, s - h, ..., s - m h
            assert covered == pytest.approx(dist, rel=1e-9)
            assert _braking_speed(dist * (1 + 1e-6), a, dt) >= s  # monotonic
    assert _braking_speed(0.0, 1.0, 0.01) == 0.0
    assert _braking_speed(2.0, 0.5, 0.01) == pytest.approx(math.sqrt(2 * 0.5 * 2.0), abs=0.5 * 0.01)


def test_yaw_acc_max_validated():
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError):
            GuidanceConfig(yaw_acc_max=bad)


def test_disarm_drops_a_stale_yaw_target():
    lp = _flying(1.0, GuidanceConfig(), yaw0=0.0)
    lp.g.goto(0.0, 0.0, None, 2.0)
    lp.run(1.0)
    yaw = lp.g._yaw
    lp.g.disarmed()
    lp.g.takeoff(1.0)
    lp.run(5.0)
    assert lp.rows[-1][7] == pytest.approx(yaw) and lp.rows[-1][8] == 0.0


# ----- land at a point


def _land_rows(lp: Loop, x: float, y: float, h0: float) -> tuple[np.ndarray, int]:
    """Rows from a land(x, y) until landed and the first row after the highest more than 2 cm below h0 [m]."""
    n0 = len(lp.rows)
    lp.g.land(x, y)
    assert lp.g.mode == "LAND"
    lp.run(120.0, until=lambda lp: lp.g.landed)
    assert lp.g.landed
    r = lp.array()[n0 - 1:]
    k_top = int(np.argmax(r[:, 6]))
    return r, k_top + int(np.argmax(r[k_top:, 6] < h0 - 0.02))


def test_land_at_a_point_flies_there_then_descends():
    c = GuidanceConfig(cruise_speed=1.5, accel_max=0.8, descent_speed=0.5)
    lp = _flying(3.0, c)
    r, k = _land_rows(lp, 4.0, -3.0, 3.0)
    d = np.hypot(r[:, 0] - 4.0, r[:, 1] + 3.0)
    assert k > 0 and d[k] < 1e-3  # over the land point before the height dropped by 2 cm
    assert np.all(np.abs(r[:k, 6] - 3.0) < 0.02) and np.max(r[:, 6]) <= 3.0 + 1e-9  # flown at its height
    assert np.allclose(r[k:, 0:2], [4.0, -3.0], atol=1e-3)  # then straight down
    assert lp.est.x == pytest.approx(4.0, abs=1e-6) and lp.est.y == pytest.approx(-3.0, abs=1e-6)
    assert lp.est.h_agl == pytest.approx(c.ground_agl)
    _check_limits(r, c, c.cruise_speed)
    assert np.min(np.diff(r[:, 6])) / DT == pytest.approx(-c.descent_speed, abs=1e-6)
    # the whole approach: 5 m at 1.5 m/s with 0.8 m/s^2 ramps before any descent
    assert k * DT >= 5.0 / 1.5 + 1.5 / 0.8 - 2 * DT


def test_land_point_needs_the_acceptance_radius():
    """The vehicle sits 0.4 m off its reference: outside a 0.3 m radius it never descends, inside 0.5 m it does."""
    for radius, descends in ((0.3, False), (0.5, True)):
        lp = _flying(2.0, GuidanceConfig(acceptance_radius=radius))
        lp.offset[:] = (0.0, 0.4)
        n0 = len(lp.rows)
        lp.g.land(3.0, 0.0)
        assert lp.g.land_phase == "approach"
        lp.run(30.0)
        r = lp.array()[n0:]
        assert bool(np.min(r[:, 6]) < 1.0) is descends, radius
        assert lp.g.land_phase == ("descend" if descends else "approach")
        assert np.allclose(r[-1, 0:2], [3.0, 0.0], atol=1e-6)


def test_land_without_position_descends_at_once():
    c = GuidanceConfig()
    for xy in ((None, None), (math.nan, math.nan), (1.0, None)):
        lp = _flying(2.0, c)
        n0 = len(lp.rows)
        lp.g.land(*xy)
        assert lp.g.land_phase == "descend"
        lp.run(1.0)
        r = lp.array()[n0:]
        assert r[0, 6] < 2.0 and r[-1, 6] < 2.0 - 0.2  # descending from the first step
        assert np.allclose(r[:, 0:2], 0.0)


def test_mission_land_leg_at_a_point():
    c = GuidanceConfig(cruise_speed=1.0)
    lp = _flying(2.0, c)
    g = lp.g
    g.set_mission([Leg("waypoint", 3.0, 0.0, 2.5, seq=1), Leg("land", 3.0, 4.0, acceptance_radius=0.5, seq=2)])
    g.start_mission(0)
    n0 = len(lp.rows)
    got = []

    def collect(lp: Loop) -> bool:
        got.extend(lp.g.pop_reached())
        return lp.g.landed

    lp.run(120.0, until=collect)
    assert g.landed and got == [1, 2]
    r = lp.array()[n0:]
    k_wp = int(np.argmax(np.hypot(r[:, 0] - 3.0, r[:, 1]) < 1e-3))
    k = k_wp + int(np.argmax(r[k_wp:, 6] < 2.5 - 0.02))
    assert k > k_wp and math.hypot(r[k, 0] - 3.0, r[k, 1] - 4.0) < 1e-3
    assert np.all(np.abs(r[k_wp:k, 6] - 2.5) < 0.02)  # the approach at the last waypoint's height
    assert lp.est.x == pytest.approx(3.0, abs=1e-6) and lp.est.y == pytest.approx(4.0, abs=1e-6)
    _check_limits(r, c, c.cruise_speed)


def test_land_while_climbing_approaches_at_the_stop_height():
    """land(x, y) during a take-off climb: the climb brakes at accel_z, the approach is flown at that height."""
    c = GuidanceConfig(climb_speed=1.0, accel_z=0.5)
    g = Guidance(0.0, 0.0, 0.0, c)
    g.takeoff(10.0)
    lp = Loop(g)
    lp.run(10.0, until=lambda lp: lp.rows[-1][6] > 3.0 and abs(lp.g._h.vel[0] - 1.0) < 1e-9)
    h_stop = g._stop_h()
    r, k = _land_rows(lp, 2.0, 0.0, h_stop)
    assert g.target[2] < c.ground_agl and np.max(r[:, 6]) <= h_stop + 1e-4
    assert k > 0 and math.hypot(r[k, 0] - 2.0, r[k, 1]) < 1e-3
