"""The steppable flight core: MuJoCo multirotor, wind, sensors, estimator and controller, one control step at a time.

Per control step (`control_step`, then `physics_step`):
truth -> sensors (IMU every step, RTK fixes when they arrive, rangefinder at its rate, compass) -> estimator
-> cascaded controller -> rotor thrust commands (motor lag in MuJoCo) -> wind + aerodynamic wrench
(`xfrc_applied`, held over the control step) -> mj_step x substeps. The core knows nothing of survey plans or
logs: a driver feeds it one reference row per step (`REF_COLUMNS`) and reads its state between the two halves
(the offline survey runner `sim.flight.simulate.FlightSimulator.run`; a real-time driver following external
guidance can drive the same core).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Protocol

import mujoco
import numba
import numpy as np

from gprsar.scene import Terrain
from sim.flight.aerodynamics import AeroParams, aero_wrench_kernel
from sim.flight.airframe import GRAVITY, Airframe
from sim.flight.controller import CascadeController
from sim.flight.estimator import EstimatorConfig, StateEstimator, quat_to_rot
from sim.flight.mjcf import FlightModel

# one reference row per control step: position [m], velocity [m/s], acceleration feed-forward [m/s^2] (ENU),
# height above ground [m], yaw [rad], yaw rate [rad/s], yaw acceleration [rad/s^2]
REF_COLUMNS = ("x", "y", "vx", "vy", "ax", "ay", "h_agl", "yaw", "yaw_rate", "yaw_acc")


class WindModel(Protocol):
    def update(self, t: float, pos_enu: np.ndarray, vel_enu: np.ndarray) -> np.ndarray: ...


class RtkModel(Protocol):
    def update(self, t: float, antenna_pos_enu_true: np.ndarray) -> Any: ...


class RangefinderModel(Protocol):
    def measure(self, pos_enu_sensor: np.ndarray, q_body_to_enu: np.ndarray, terrain: Terrain) -> float: ...


class ImuModel(Protocol):
    def measure(self, dt: float, angvel_body: np.ndarray, specific_force_body: np.ndarray) -> tuple: ...


@numba.njit(cache=True)
def truth_kernel(qpos: np.ndarray, qvel: np.ndarray, vel_prev: np.ndarray, dt: float, ref_off: np.ndarray,
                 rtk_off: np.ndarray, rf_off: np.ndarray, rot: np.ndarray, out: np.ndarray) -> None:
    """From the free-joint state: rot (body->ENU) and out = [ref pos 3, ref vel 3, antenna 3, rangefinder 3,
    specific force at the hub in body 3, hub velocity 3]; vel_prev (hub velocity one step ago) is updated."""
    quat_to_rot(qpos[3:7], rot)
    wx, wy, wz = qvel[3], qvel[4], qvel[5]
    for k in range(3):
        out[k] = qpos[k] + rot[k, 0] * ref_off[0] + rot[k, 1] * ref_off[1] + rot[k, 2] * ref_off[2]
        out[6 + k] = qpos[k] + rot[k, 0] * rtk_off[0] + rot[k, 1] * rtk_off[1] + rot[k, 2] * rtk_off[2]
        out[9 + k] = qpos[k] + rot[k, 0] * rf_off[0] + rot[k, 1] * rf_off[1] + rot[k, 2] * rf_off[2]
    # velocity of the reference point: v_hub + R (omega x r)
    cx = wy * ref_off[2] - wz * ref_off[1]
    cy = wz * ref_off[0] - wx * ref_off[2]
    cz = wx * ref_off[1] - wy * ref_off[0]
    for k in range(3):
        out[3 + k] = qvel[k] + rot[k, 0] * cx + rot[k, 1] * cy + rot[k, 2] * cz
    # specific force at the hub: mean acceleration over the last step minus gravity, in body axes
    ax = (qvel[0] - vel_prev[0]) / dt
    ay = (qvel[1] - vel_prev[1]) / dt
    az = (qvel[2] - vel_prev[2]) / dt + GRAVITY
    for k in range(3):
        out[12 + k] = rot[0, k] * ax + rot[1, k] * ay + rot[2, k] * az
        out[15 + k] = qvel[k]
        vel_prev[k] = qvel[k]


def _height_from_range(rangefinder: Any) -> Callable[[float, np.ndarray], float]:
    fn = getattr(rangefinder, "height_from_range", None)
    if fn is not None:
        return fn
    from sim.sense import rangefinder as rf_module

    return rf_module.height_from_range


class FlightCore:
    """One vehicle in flight: MuJoCo state at hover, sensors, aligned estimator and reset controller.

    Read between `control_step` and `physics_step` (the state the control step acted on): `t` [s],
    `pos_ref_enu`, `vel_ref_enu` (payload reference point, true), `q_body_to_enu`, `angvel_body`, `wind_enu`,
    `thrust` (rotor thrusts [N] after the motor lag), `est` (the StateEstimator); sensor records `rtk_fixes`
    (t_meas, t_avail, x, y, z, quality) and `rf_samples` (t, range, height).
    """

    def __init__(self, fm: FlightModel, airframe: Airframe, controller: CascadeController,
                 est_config: EstimatorConfig, *, terrain: Terrain, wind: WindModel, rtk: RtkModel,
                 rangefinder: RangefinderModel, imu: ImuModel, dt: float, substeps: int, rf_every: int,
                 ref_off_body: np.ndarray, rtk_off_body: np.ndarray, rf_off_body: np.ndarray, height_agl: float,
                 seed: int, fly_on_truth: bool = False, align_time: float = 5.0) -> None:
        self.fm, self.m, self.d = fm, fm.model, mujoco.MjData(fm.model)
        self.airframe, self.controller, self.aero = airframe, controller, AeroParams.from_airframe(airframe)
        self.terrain, self.wind, self.rtk, self.rangefinder, self.imu = terrain, wind, rtk, rangefinder, imu
        self.dt, self.substeps, self.rf_every = dt, int(substeps), int(rf_every)
        self._ref_off, self._rtk_off, self._rf_off = ref_off_body, rtk_off_body, rf_off_body
        self.fly_on_truth, self.align_time = fly_on_truth, float(align_time)
        self.k = 0  # control steps done
        self._init_physics()
        self._rng_compass = np.random.default_rng(np.random.SeedSequence([int(seed), 7]))
        self._heading_sigma = math.radians(est_config.heading_noise_deg)
        self.est = StateEstimator(est_config, np.array(self._qpos[0:3]), np.array(self._qpos[3:7]),
                                  ref_lever_body=self._ref_off, rtk_lever_body=self._rtk_off,
                                  rangefinder_lever_body=self._rf_off, height_agl=height_agl)
        if self.align_time > 0:
            self._align()
        self.controller.reset()
        self._h_from_r = _height_from_range(rangefinder)
        self._ref = np.zeros(len(REF_COLUMNS) + 1)  # + the estimator's ground climb rate [m/s]
        self._rate_true = np.zeros(3)
        self._wrench = np.zeros(6)
        self._xfrc = self.d.xfrc_applied[fm.body_airframe]
        self.wind_enu = np.zeros(3)
        self.rtk_fixes: list[tuple[float, float, float, float, float, int]] = []
        self.rf_samples: list[tuple[float, float, float]] = []

    def _init_physics(self) -> None:
        """Rotors at hover thrust, forward kinematics, first truth evaluation."""
        m, d, af = self.m, self.d, self.airframe
        d.act[:] = af.hover_thrust
        d.ctrl[:] = af.hover_thrust
        mujoco.mj_forward(m, d)
        self._qpos, self._qvel = d.qpos, d.qvel
        self.rot = np.zeros((3, 3))  # body -> ENU, truth
        self._tr = np.zeros(18)
        self._vel_prev = np.array(self._qvel[0:3])
        self._truth()

    def _align(self) -> None:
        """Pre-flight gyro calibration: average the IMU at rest (level, on the ground) for `align_time` s."""
        n = max(1, int(round(self.align_time / self.dt)))
        f_rest = self.rot.T @ np.array([0.0, 0.0, GRAVITY])
        zero = np.zeros(3)
        acc = np.zeros(3)
        for _ in range(n):
            gyro, _accel = self.imu.measure(self.dt, zero, f_rest)
            acc += gyro
        self.est.gyro_bias[:] = acc / n

    def _truth(self) -> None:
        truth_kernel(self._qpos, self._qvel, self._vel_prev, self.dt, self._ref_off, self._rtk_off, self._rf_off,
                     self.rot, self._tr)

    @property
    def t(self) -> float:
        """Simulation time of the current control step [s]."""
        return self.k * self.dt

    @property
    def pos_ref_enu(self) -> np.ndarray:
        """True position of the payload reference point [m, ENU] (a view)."""
        return self._tr[0:3]

    @property
    def vel_ref_enu(self) -> np.ndarray:
        """True velocity of the payload reference point [m/s, ENU] (a view)."""
        return self._tr[3:6]

    @property
    def q_body_to_enu(self) -> np.ndarray:
        """True attitude quaternion (w, x, y, z) (a view of the MuJoCo state)."""
        return self._qpos[3:7]

    @property
    def angvel_body(self) -> np.ndarray:
        """True angular velocity [rad/s, body] (a view of the MuJoCo state)."""
        return self._qvel[3:6]

    @property
    def thrust(self) -> np.ndarray:
        """Rotor thrusts after the motor lag [N] (a view of the MuJoCo actuator state)."""
        return self.d.act

    def step(self, ref: np.ndarray) -> None:
        """One control step on reference row `ref` (REF_COLUMNS; SI units) followed by its physics steps."""
        self.control_step(ref)
        self.physics_step()

    def control_step(self, ref: np.ndarray) -> None:
        """Truth -> sensors -> estimator -> controller -> wind and aerodynamic wrench at t = k dt [s]."""
        t = self.k * self.dt
        self._truth()
        self._sense(t)
        self._control(ref)
        self._apply_wind(t)

    def physics_step(self) -> None:
        """Advance MuJoCo by one control step (`substeps` physics steps) with the wrench held."""
        mujoco.mj_step(self.m, self.d, nstep=self.substeps)
        self.k += 1

    def _sense(self, t: float) -> None:
        """IMU + compass prediction, RTK fix and rangefinder updates of the estimator (recorded)."""
        est, tr, dt, rot = self.est, self._tr, self.dt, self.rot
        gyro, accel = self.imu.measure(dt, self.angvel_body, tr[12:15])
        heading = math.atan2(rot[1, 0], rot[0, 0]) + self._rng_compass.normal(0.0, self._heading_sigma)
        est.predict(t, dt, gyro, accel, heading)
        fix = self.rtk.update(t, tr[6:9])
        if fix is not None:
            p = fix.pos_enu
            est.update_rtk(float(fix.t_meas), p, int(fix.quality))
            self.rtk_fixes.append((float(fix.t_meas), float(fix.t_avail), float(p[0]), float(p[1]), float(p[2]),
                                   int(fix.quality)))
        if self.k % self.rf_every == 0:
            r = float(self.rangefinder.measure(tr[9:12], self.q_body_to_enu, self.terrain))
            h = float(self._h_from_r(r, est.q)) if math.isfinite(r) else math.nan
            est.update_range(dt * self.rf_every, h)
            self.rf_samples.append((t, r, h))

    def _control(self, ref: np.ndarray) -> None:
        """Rotor thrust commands from the estimate (or the truth when fly_on_truth)."""
        est, buf = self.est, self._ref
        buf[:len(REF_COLUMNS)] = ref[:len(REF_COLUMNS)]
        buf[len(REF_COLUMNS)] = est.ground_rate
        if self.fly_on_truth:
            pos_ref = self.pos_ref_enu
            self._rate_true[:] = self.angvel_body
            h_true = float(pos_ref[2] - self.terrain.height(pos_ref[0], pos_ref[1]))
            thrust = self.controller.update(self.dt, pos_ref, self.vel_ref_enu, self.rot, self._rate_true, h_true,
                                            buf)
        else:
            thrust = self.controller.update(self.dt, est.pos, est.vel, est.rot, est.rate, est.height_agl, buf)
        self.d.ctrl[:] = thrust

    def _apply_wind(self, t: float) -> None:
        """Wind at the current state and the aerodynamic wrench, held over the control step."""
        aero, tr = self.aero, self._tr
        self.wind_enu = self.wind.update(t, self.pos_ref_enu, self.vel_ref_enu)
        aero_wrench_kernel(self.rot, tr[15:18], self.angvel_body, self.wind_enu, self.d.act, aero.cda,
                           aero.rotor_pos_body, aero.cop_body, aero.com_body, aero.rotor_drag_coeff,
                           aero.inflow_coeff, aero.air_density, self._wrench)
        self._xfrc[:] = self._wrench
