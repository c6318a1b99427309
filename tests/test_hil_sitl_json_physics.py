"""The SITL twin vehicle: motor mapping, closed-form physics checks, attitude response to ArduPilot's mixes."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hil.frames import euler_frd_ned, q_flu_enu_to_frd_ned
from hil.twin.ardupilot_json_physics import ArduPilotJsonPhysics, PhysicsConfig, euler_from_q_frd_ned
from hil.twin.ardupilot_motors import (
    PwmMotorModel, ap_frame, ardupilot_airframe, motor_map, rotor_thrust,
)
from sim.flight.airframe import m600_pro
from sim.sense.rangefinder import LaserRangefinder, RangefinderConfig
from sim.wind.wind_field import WindConfig, WindField

G = 9.80665
RATE = 400  # Hz


def _vehicle(frame="quad-x", **cfg):
    af = ardupilot_airframe(m600_pro(), frame)
    kw = {k: cfg.pop(k) for k in ("wind", "rangefinder") if k in cfg}
    return ArduPilotJsonPhysics(af, frame, config=PhysicsConfig(**cfg), **kw), af


def _hover_pwm(af):
    return PwmMotorModel().pwm_for_fraction(af.hover_thrust / af.thrust_max)


def _run(ph, pwm, seconds, rate=RATE):
    for _ in range(int(round(seconds * rate))):
        ph.step(pwm, rate)
    return ph.state()


def test_motor_maps_by_position_and_spin():
    quad = ardupilot_airframe(m600_pro(), "quad-x")
    assert motor_map(quad, "quad-x").servo_to_rotor == (0, 2, 1, 3)
    assert motor_map(ardupilot_airframe(m600_pro(), "hexa-x"), "hexa-x").servo_to_rotor == (5, 2, 1, 4, 0, 3)
    pos, spin = quad.rotor_positions_body(), quad.rotor_spin()
    # ArduPilot quad X: M1 front-right CCW, M2 back-left CCW, M3 front-left CW, M4 back-right CW (FLU: y > 0 left)
    for ch, (fwd, left, ccw) in enumerate([(1, 0, 1), (0, 1, 1), (1, 1, 0), (0, 0, 0)]):
        r = motor_map(quad, "quad-x").servo_to_rotor[ch]
        assert (pos[r, 0] > 0) == bool(fwd) and (pos[r, 1] > 0) == bool(left) and (spin[r] > 0) == bool(ccw)
    with pytest.raises(ValueError, match="spins"):
        motor_map(m600_pro(), "hexa-x")  # the default ring (front-left CCW) mirrors ArduPilot's spin pattern


def test_pwm_thrust_curve():
    m = PwmMotorModel()
    assert m.thrust_fraction(np.array([0, 900, 1000, 2000, 2100])).tolist() == [0, 0, 0, 1, 1]
    assert m.thrust_fraction(1500) == pytest.approx(0.35 * 0.5 + 0.65 * 0.25)
    assert m.thrust_fraction(m.pwm_for_fraction(0.37)) == pytest.approx(0.37)
    mm = motor_map(ardupilot_airframe(m600_pro(), "quad-x"), "quad-x")
    t = rotor_thrust([2000, 1000, 1000, 1000, 1500], mm, m, 50.0)  # extra channels ignored
    assert t.tolist() == [50.0, 0.0, 0.0, 0.0]  # servo 1 -> rotor 0


def test_euler_matches_hil_frames():
    rng = np.random.default_rng(3)
    for q in Rotation.random(20, random_state=rng).as_quat():
        q_enu = np.array([q[3], q[0], q[1], q[2]])
        assert euler_from_q_frd_ned(q_flu_enu_to_frd_ned(q_enu)) == pytest.approx(euler_frd_ned(q_enu), abs=1e-9)


def test_at_rest_on_the_ground_specific_force_is_up():
    ph, _ = _vehicle()
    s = _run(ph, [1000] * 4, 0.5)
    assert s.accel_body == pytest.approx((0.0, 0.0, -G), abs=1e-3)  # FRD: specific force up = -z
    assert s.position == pytest.approx((0.0, 0.0, 0.0), abs=2e-3) and s.velocity == pytest.approx((0, 0, 0), abs=1e-3)
    assert s.attitude == pytest.approx((0.0, 0.0, 0.0), abs=1e-4) and s.quaternion[0] == pytest.approx(1.0)


def test_free_fall_with_motors_off():
    ph, _ = _vehicle(spawn_height=20.0, aero=False)
    z0 = ph.state().position[2] if ph.frames else -20.0
    for k in range(1, RATE + 1):
        ph.step([1000] * 4, RATE)
        if k % 100 == 0:
            s = ph.state()
            t = k / RATE
            assert s.timestamp == pytest.approx(t, abs=1e-12)
            assert s.position[2] - z0 == pytest.approx(0.5 * G * t * t, rel=0.01)  # NED down
            assert s.velocity[2] == pytest.approx(G * t, rel=1e-6)
            assert s.accel_body == pytest.approx((0, 0, 0), abs=1e-6)  # free fall: no specific force


def test_free_fall_with_drag_falls_less():
    ph, _ = _vehicle(spawn_height=20.0)
    s = _run(ph, [1000] * 4, 1.0)
    assert 0.9 * 0.5 * G < s.position[2] + 20.0 < 0.5 * G
    assert s.accel_body[2] < -0.1  # drag felt as an upward specific force


def test_equal_hover_pwm_holds_level_with_near_zero_vertical_acceleration():
    ph, af = _vehicle(spawn_height=10.0)
    s = _run(ph, [round(_hover_pwm(af))] * 4, 1.5)
    assert s.accel_body[2] == pytest.approx(-G, abs=0.15)
    assert max(abs(a) for a in s.attitude[:2]) < 1e-6 and max(abs(w) for w in s.gyro) < 1e-6


@pytest.mark.parametrize("frame", ["quad-x", "hexa-x"])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_ardupilot_mix_turns_the_right_way(frame, axis):
    ph, af = _vehicle(frame, spawn_height=10.0)
    hover = _hover_pwm(af)
    _run(ph, [round(hover)] * af.n_rotors, 0.5)
    motors = ap_frame(frame).motors
    fac = [(m.roll_factor, m.pitch_factor, float(m.yaw_factor))[axis] for m in motors]
    s = _run(ph, [round(hover + 40 * f) for f in fac], 0.3)  # ArduPilot: out_i = thr + roll*Rf + pitch*Pf + yaw*Yf
    assert s.gyro[axis] > 0.02  # FRD: roll right, pitch up, yaw clockwise seen from above
    others = [s.gyro[k] for k in range(3) if k != axis]
    assert max(abs(w) for w in others) < 0.1 * s.gyro[axis]
    if axis < 2:
        assert s.attitude[axis] > 0.002


def test_frame_rate_sets_the_step_and_time():
    ph, _ = _vehicle()
    ph.step([1000] * 4, 1200)
    assert ph.m.opt.timestep == pytest.approx(1 / 1200) and ph.state().timestamp == pytest.approx(1 / 1200)
    ph.step([1000] * 4, 50)
    assert ph.m.opt.timestep == pytest.approx(0.02 / 10) and ph.state().timestamp == pytest.approx(1 / 1200 + 0.02)


def test_rangefinder_reads_height_above_terrain():
    rf = LaserRangefinder(RangefinderConfig(rate_hz=50.0, sigma=0.0, dropout_prob=0.0), np.random.default_rng(0))
    ph, af = _vehicle(spawn_height=5.0, aero=False, rangefinder=rf)
    ph.step([round(_hover_pwm(af))] * 4, RATE)
    s = ph.state()
    sensor_z = ph.pos_enu[2] - af.payload_offset + af.rangefinder_body[2]
    assert len(s.rangefinders) == 1 and s.rangefinders[0] == pytest.approx(sensor_z, abs=1e-3)
    ph.step([round(_hover_pwm(af))] * 4, RATE)
    assert ph.state().rangefinders == ()  # 50 Hz reading, 400 Hz frames: not fresh at the next frame


def test_steady_wind_pushes_the_vehicle_downwind():
    wind = WindField(WindConfig(mean_speed=5.0, direction_deg=270.0, turbulence="none", random_gust_rate=0.0))
    ph, af = _vehicle(spawn_height=10.0, wind=wind)
    s = _run(ph, [round(_hover_pwm(af))] * 4, 1.0)
    assert s.velocity[1] > 0.1 and abs(s.velocity[0]) < 0.2 * s.velocity[1]  # wind from the west: drift east
    assert np.all(np.isfinite(ph.wind_enu)) and ph.wind_enu[0] > 3.0
