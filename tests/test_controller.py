"""Cascaded controller, mixer and reference path: signs, hover, sweep tracking, terrain following."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from gprsar.radar.array_presets import array_preset
from gprsar.scene import Terrain
from sim.flight.airframe import m600_pro
from sim.flight.controller import CascadeController, allocation_matrix
from sim.flight.reference import build_reference, quintic_coeffs
from sim.flight.simulate import FlightSimulator
from sim.plan.survey_plan import SurveyPlan, Sweep

sys.path.insert(0, str(Path(__file__).parent))
from flight_fakes import FakeImu, FakeRangefinder, FakeRtk, SteadyWind  # noqa: E402

YAW90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # body x -> ENU +y


def perfect_sim(plan, terrain=Terrain(), wind=(0.0, 0.0, 0.0), **kw):
    rng = np.random.default_rng(0)
    return FlightSimulator(plan, terrain=terrain, wind=SteadyWind(wind), rtk=FakeRtk(rng, rate=20.0),
                           rangefinder=FakeRangefinder(rng), imu=FakeImu(rng), geometry=array_preset("array-3x4"),
                           seed=0, align_time=0.0, **kw)


def test_mixer_inverts_allocation_and_hover_is_equilibrium():
    af = m600_pro()
    a = allocation_matrix(af)
    c = CascadeController(af)
    assert np.allclose(a @ c.params.mixer, np.eye(4), atol=1e-12)
    ref = np.array([0, 0, 0, 0, 0, 0, 1.5, math.pi / 2, 0, 0, 0.0])
    th = c.update(0.01, np.zeros(3), np.zeros(3), YAW90, np.zeros(3), 1.5, ref)
    assert np.allclose(th, af.hover_thrust, rtol=1e-12)


def test_position_error_tilts_towards_the_reference():
    af = m600_pro()
    a = allocation_matrix(af)
    for err, axis, sign in (((0.5, 0.0), 0, +1), ((0.0, 0.5), 1, +1)):
        c = CascadeController(af)
        ref = np.array([err[0], err[1], 0, 0, 0, 0, 1.5, math.pi / 2, 0, 0, 0.0])
        th = c.update(0.01, np.zeros(3), np.zeros(3), YAW90, np.zeros(3), 1.5, ref)
        tau = a @ th
        # ENU +x is body -y: leaning that way is a positive roll; ENU +y is body +x: a positive (nose-down) pitch
        assert sign * tau[1 + axis] > 0
    c = CascadeController(af)  # too low: more collective
    th = c.update(0.01, np.zeros(3), np.zeros(3), YAW90, np.zeros(3), 1.3,
                  np.array([0, 0, 0, 0, 0, 0, 1.5, math.pi / 2, 0, 0, 0.0]))
    assert th.sum() > af.mass * 9.80665


def test_reference_is_smooth_bounded_and_at_speed():
    plan = SurveyPlan("U-20", (0, 0.4, 0, 4), 1.5, 0.5,
                      (Sweep(0, 0.0, -1, 5), Sweep(1, 0.2, 5, -1), Sweep(2, 0.4, -1, 5)))
    ref = build_reference(plan, accel_max=0.5, heading="nose-forward")
    s = ref.sample_rate(1000.0)
    assert np.abs(np.diff(s.pos, axis=0)).max() < 0.5 * 1e-3 * 1.01 + 1e-9  # |v| <= 0.5 m/s: continuous
    assert np.abs(np.diff(s.vel, axis=0)).max() < 0.51e-3  # |a| <= 0.5 m/s^2: velocity continuous
    assert np.abs(s.acc).max() <= 0.5 * 1.001
    on = s.sweep >= 0
    assert np.allclose(s.vel[on, 1], 0.5 * s.direction[on]) and np.allclose(s.vel[on, 0], 0.0)
    for sw in plan.sweeps:
        m = s.sweep == sw.index
        assert np.allclose(s.pos[m, 0], sw.x)
        assert s.pos[m, 1].min() >= min(sw.y_start, sw.y_end) - 1e-9
    # nose forward: heading +y on forward sweeps, -y on backward, turning through east (the next sweep's side)
    assert np.allclose(np.cos(s.yaw[s.direction > 0] - math.pi / 2), 1.0)
    assert np.allclose(np.cos(s.yaw[s.direction < 0] + math.pi / 2), 1.0)
    turn = (s.t > ref.sweep_intervals()[0][3]) & (s.t < ref.sweep_intervals()[1][2])
    assert np.cos(s.yaw[turn]).min() > -1e-9
    c = quintic_coeffs(0.0, 0.5, 0.2, -0.5, 3.0)
    t = 3.0
    assert sum(c[k] * t**k for k in range(6)) == pytest.approx(0.2)
    assert sum(k * c[k] * t ** (k - 1) for k in range(1, 6)) == pytest.approx(-0.5)
    with pytest.raises(ValueError, match="heading"):
        build_reference(plan, heading="sideways")


def test_calm_hover_holds_position():
    plan = SurveyPlan("U-20", (0, 0.2, 0, 1), 1.5, 0.5, (Sweep(0, 0.0, 0.0, 0.5),))
    log = perfect_sim(plan, hold_start=8.0).run()
    m = log.t < 8.0
    assert np.abs(log.pos_enu[m, :2] - log.ref_pos_enu[m, :2]).max() < 1e-3
    assert np.abs(log.height_agl_true[m] - 1.5).max() < 1e-3


def test_straight_sweep_tracking_perfect_sensors():
    plan = SurveyPlan("U-20", (0, 0.2, 0, 6), 1.5, 0.5, (Sweep(0, 0.0, -1.0, 7.0),))
    log = perfect_sim(plan, heading="nose-forward").run()
    ct = log.cross_track_error()
    assert np.sqrt(np.nanmean(ct**2)) < 0.005
    assert np.sqrt(np.mean(log.tracking_error()[log.on_sweep] ** 2)) < 0.01
    fixed = perfect_sim(plan, heading="fixed").run()
    assert np.sqrt(np.nanmean(fixed.cross_track_error() ** 2)) < 0.005


def test_straight_sweep_tracking_noisy_sensors():
    plan = SurveyPlan("U-20", (0, 0.2, 0, 6), 1.5, 0.5, (Sweep(0, 0.0, -1.0, 7.0),))
    rng = np.random.default_rng(5)
    sim = FlightSimulator(plan, terrain=Terrain(), wind=SteadyWind(), geometry=array_preset("array-3x4"), seed=5,
                          rtk=FakeRtk(rng, rate=10.0, sigma=(0.005, 0.01), latency=0.1),
                          rangefinder=FakeRangefinder(rng, sigma=0.01),
                          imu=FakeImu(rng, gyro_sigma=2e-4, accel_sigma=0.01, gyro_bias=(0.002, -0.003, 0.001)))
    log = sim.run()
    assert np.sqrt(np.nanmean(log.cross_track_error() ** 2)) < 0.02
    assert log.height_agl_std() < 0.02


def test_terrain_following_over_a_slope():
    terrain = Terrain("slope", slope_x=0.03, slope_y=0.1)
    plan = SurveyPlan("U-20", (0, 0.2, 0, 6), 1.5, 0.5, (Sweep(0, 0.0, -1.0, 7.0),))
    log = perfect_sim(plan, terrain=terrain).run()
    on = log.on_sweep
    h = log.height_agl_true[on]
    assert abs(np.mean(h) - 1.5) < 0.015 and np.std(h) < 0.01
    dz = log.pos_enu[on, 2][-1] - log.pos_enu[on, 2][0]
    dy = log.pos_enu[on, 1][-1] - log.pos_enu[on, 1][0]
    assert dz == pytest.approx(0.1 * dy, abs=0.05)  # climbs with the ground


def test_bad_rates_raise():
    plan = SurveyPlan("U-20", (0, 0.2, 0, 1), 1.5, 0.5, (Sweep(0, 0.0, 0.0, 0.5),))
    with pytest.raises(ValueError, match="physics_dt"):
        perfect_sim(plan, control_rate_hz=300.0)
    with pytest.raises(ValueError, match="log_rate_hz"):
        perfect_sim(plan, log_rate_hz=30.0)
