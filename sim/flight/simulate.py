"""Fly a `SurveyPlan` with the MuJoCo multirotor through wind, on the estimated state, and log the flight.

Per control step (default 100 Hz; physics at 2 ms, 5 MuJoCo steps per control step):
truth -> sensors (IMU every step, RTK fixes when they arrive, rangefinder at its rate, compass) -> estimator
-> cascaded controller -> rotor thrust commands (motor lag in MuJoCo) -> wind + aerodynamic wrench
(`xfrc_applied`) -> mj_step. The truth, estimate and reference are logged at `log_rate_hz`.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable, Protocol

import mujoco
import numba
import numpy as np

from gprsar.radar.array_presets import ArrayGeometry
from gprsar.scene import Terrain
from sim.flight.aerodynamics import AeroParams, aero_wrench_kernel
from sim.flight.airframe import GRAVITY, Airframe, m600_pro
from sim.flight.controller import CascadeController, ControllerGains
from sim.flight.estimator import EstimatorConfig, StateEstimator, quat_to_rot
from sim.flight.flight_log import FlightLog
from sim.flight.mjcf import build_model
from sim.flight.reference import build_reference
from sim.plan.heading import DEFAULT_HEADING, Heading
from sim.plan.survey_plan import SurveyPlan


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


class FlightSimulator:
    """One survey flight: the MuJoCo model, the sensor/estimator/controller chain and the recorder."""

    def __init__(self, plan: SurveyPlan, *, terrain: Terrain, wind: WindModel, rtk: RtkModel,
                 rangefinder: RangefinderModel, imu: ImuModel, geometry: ArrayGeometry, seed: int,
                 airframe: Airframe | None = None, gains: ControllerGains | None = None,
                 estimator: EstimatorConfig | None = None, control_rate_hz: float = 100.0,
                 log_rate_hz: float = 50.0, rangefinder_rate_hz: float = 50.0, physics_dt: float = 0.002,
                 integrator: str = "implicitfast", fly_on_truth: bool = False, accel_max: float = 0.5,
                 accel_lead: float = 0.15, align_time: float = 5.0, heading: Heading = DEFAULT_HEADING,
                 hold_start: float = 3.0) -> None:
        if control_rate_hz <= 0 or log_rate_hz <= 0 or rangefinder_rate_hz <= 0:
            raise ValueError("control, log and rangefinder rates must be > 0 Hz")
        substeps = 1.0 / (control_rate_hz * physics_dt)
        if abs(substeps - round(substeps)) > 1e-6 or round(substeps) < 1:
            raise ValueError(f"1/control_rate_hz must be a multiple of physics_dt ({physics_dt} s), "
                             f"got control_rate_hz={control_rate_hz}")
        for name, rate in (("log_rate_hz", log_rate_hz), ("rangefinder_rate_hz", rangefinder_rate_hz)):
            r = control_rate_hz / rate
            if abs(r - round(r)) > 1e-6 or round(r) < 1:
                raise ValueError(f"{name} must divide control_rate_hz ({control_rate_hz}), got {rate}")
        self.plan, self.terrain, self.geometry = plan, terrain, geometry
        self.wind, self.rtk, self.rangefinder, self.imu = wind, rtk, rangefinder, imu
        self.airframe = airframe or m600_pro()
        self.est_config = estimator or EstimatorConfig()
        self.gains = gains or ControllerGains()
        self.seed = int(seed)
        self.dt = 1.0 / control_rate_hz
        self.substeps = int(round(substeps))
        self.log_every = int(round(control_rate_hz / log_rate_hz))
        self.rf_every = int(round(control_rate_hz / rangefinder_rate_hz))
        self.fly_on_truth = fly_on_truth
        self.accel_lead = float(accel_lead)
        self.align_time = float(align_time)
        self.reference = build_reference(plan, accel_max=accel_max, heading=heading, hold_start=hold_start)
        ref0 = self.reference.sample(np.array([0.0]))
        x0, y0 = float(ref0.pos[0, 0]), float(ref0.pos[0, 1])
        af = self.airframe
        self._ref_off = np.array([0.0, 0.0, -af.payload_offset])
        self._rtk_body = np.asarray(af.rtk_antenna_body, dtype=np.float64)
        self._rf_body = np.asarray(af.rangefinder_body, dtype=np.float64)
        self._rtk_off = self._ref_off + self._rtk_body
        self._rf_off = self._ref_off + self._rf_body
        h0 = float(terrain.height(x0, y0)) + plan.height_agl
        hub0 = (x0, y0, h0 + af.payload_offset)
        ps = self.reference.sample(np.linspace(0, self.reference.duration, 400)).pos
        margin = 3.0
        extent = (float(ps[:, 0].min() - margin), float(ps[:, 0].max() + margin),
                  float(ps[:, 1].min() - margin), float(ps[:, 1].max() + margin))
        self.fm = build_model(af, geometry, terrain, ground_extent=extent, timestep=physics_dt,
                              integrator=integrator, hub_pos_enu=hub0, yaw=float(ref0.yaw[0]))
        self.aero = AeroParams.from_airframe(af)
        self.controller = CascadeController(af, self.gains)

    def _align(self, est: StateEstimator, rot: np.ndarray) -> None:
        """Pre-flight gyro calibration: average the IMU at rest (level, on the ground) for `align_time` s."""
        n = max(1, int(round(self.align_time / self.dt)))
        f_rest = rot.T @ np.array([0.0, 0.0, GRAVITY])
        zero = np.zeros(3)
        acc = np.zeros(3)
        for _ in range(n):
            gyro, _accel = self.imu.measure(self.dt, zero, f_rest)
            acc += gyro
        est.gyro_bias[:] = acc / n

    def run(self, progress: Callable[[float, float], None] | None = None) -> FlightLog:
        """Fly the whole reference path and return the log; progress(t_sim, t_total) is called every ~10 s sim."""
        m = self.fm.model
        d = mujoco.MjData(m)
        af, dt, plan = self.airframe, self.dt, self.plan
        n_rot = af.n_rotors
        d.act[:] = af.hover_thrust
        d.ctrl[:] = af.hover_thrust
        mujoco.mj_forward(m, d)
        n_steps = int(math.floor(self.reference.duration / dt)) + 1
        ref_s = self.reference.sample(np.arange(n_steps) * dt)
        ref_tab = np.zeros((n_steps, 11))
        ref_tab[:, 0:2] = ref_s.pos
        ref_tab[:, 2:4] = ref_s.vel
        # acceleration feed-forward taken `accel_lead` ahead: it makes up for the attitude + motor lag
        ref_tab[:, 4:6] = self.reference.sample(np.arange(n_steps) * dt + self.accel_lead).acc
        ref_tab[:, 6] = plan.height_agl
        ref_tab[:, 7] = ref_s.yaw
        ref_tab[:, 8] = ref_s.yaw_rate
        ref_tab[:, 9] = ref_s.yaw_acc
        rng_compass = np.random.default_rng(np.random.SeedSequence([self.seed, 7]))
        heading_noise = rng_compass.normal(0.0, math.radians(self.est_config.heading_noise_deg), n_steps)

        qpos, qvel = d.qpos, d.qvel
        rot = np.zeros((3, 3))
        tr = np.zeros(18)
        vel_prev = np.array(qvel[0:3])
        truth_kernel(qpos, qvel, vel_prev, dt, self._ref_off, self._rtk_off, self._rf_off, rot, tr)
        est = StateEstimator(self.est_config, np.array(qpos[0:3]), np.array(qpos[3:7]),
                             ref_lever_body=self._ref_off, rtk_lever_body=self._rtk_off,
                             rangefinder_lever_body=self._rf_off, height_agl=plan.height_agl)
        if self.align_time > 0:
            self._align(est, rot)
        ctrl = self.controller
        ctrl.reset()
        aero = self.aero
        wrench = np.zeros(6)
        xfrc = d.xfrc_applied[self.fm.body_airframe]
        act = d.act
        ctrl_out = d.ctrl
        h_from_r = _height_from_range(self.rangefinder)
        terrain = self.terrain
        n_log = (n_steps - 1) // self.log_every + 1
        L = {k: np.zeros((n_log, 3)) for k in ("pos", "vel", "angvel", "wind", "epos", "evel", "rpos", "rvel")}
        Lq = np.zeros((n_log, 4))
        Leq = np.zeros((n_log, 4))
        Leh = np.zeros(n_log)
        Lth = np.zeros((n_log, n_rot))
        Lt = np.zeros(n_log)
        rtk_log: list[tuple[float, float, float, float, float, int]] = []
        rf_log: list[tuple[float, float, float]] = []
        wind_f, rtk_f, rf_f, imu_f = self.wind.update, self.rtk.update, self.rangefinder.measure, self.imu.measure
        k_ax, k_h, rho = aero.inflow_coeff, aero.rotor_drag_coeff, aero.air_density
        truth_mode = self.fly_on_truth
        rate_true = np.zeros(3)
        wall0 = time.perf_counter()
        next_progress = 10.0
        j = 0
        for k in range(n_steps):
            t = k * dt
            truth_kernel(qpos, qvel, vel_prev, dt, self._ref_off, self._rtk_off, self._rf_off, rot, tr)
            pos_ref = tr[0:3]
            vel_ref = tr[3:6]
            angvel = qvel[3:6]
            # sensors and estimate
            gyro, accel = imu_f(dt, angvel, tr[12:15])
            est.predict(t, dt, gyro, accel, math.atan2(rot[1, 0], rot[0, 0]) + heading_noise[k])  # compass
            fix = rtk_f(t, tr[6:9])
            if fix is not None:
                p = fix.pos_enu
                est.update_rtk(float(fix.t_meas), p, int(fix.quality))
                rtk_log.append((float(fix.t_meas), float(fix.t_avail), float(p[0]), float(p[1]), float(p[2]),
                                int(fix.quality)))
            if k % self.rf_every == 0:
                q_true = qpos[3:7]
                r = float(rf_f(tr[9:12], q_true, terrain))
                h = float(h_from_r(r, est.q)) if math.isfinite(r) else math.nan
                est.update_range(dt * self.rf_every, h)
                rf_log.append((t, r, h))
            # control
            ref_k = ref_tab[k]
            ref_k[10] = est.ground_rate
            if truth_mode:
                rate_true[:] = angvel
                h_true = float(pos_ref[2] - terrain.height(pos_ref[0], pos_ref[1]))
                thrust = ctrl.update(dt, pos_ref, vel_ref, rot, rate_true, h_true, ref_k)
            else:
                thrust = ctrl.update(dt, est.pos, est.vel, est.rot, est.rate, est.height_agl, ref_k)
            ctrl_out[:] = thrust
            # wind and aerodynamics (at the current state, held over the control step)
            wind = wind_f(t, pos_ref, vel_ref)
            aero_wrench_kernel(rot, tr[15:18], angvel, wind, act, aero.cda, aero.rotor_pos_body, aero.cop_body,
                               aero.com_body, k_h, k_ax, rho, wrench)
            xfrc[:] = wrench
            if k % self.log_every == 0 and j < n_log:
                Lt[j] = t
                L["pos"][j] = pos_ref
                L["vel"][j] = vel_ref
                L["angvel"][j] = angvel
                L["wind"][j] = wind
                L["epos"][j] = est.pos
                L["evel"][j] = est.vel
                L["rpos"][j, 0:2] = ref_tab[k, 0:2]
                L["rvel"][j, 0:2] = ref_tab[k, 2:4]
                Lq[j] = qpos[3:7]
                Leq[j] = est.q
                Leh[j] = est.height_agl
                Lth[j] = act
                j += 1
            mujoco.mj_step(m, d, nstep=self.substeps)
            if progress is not None and t >= next_progress:
                progress(t, self.reference.duration)
                next_progress += 10.0
        wall = time.perf_counter() - wall0
        Lt, n_used = Lt[:j], j
        pos = L["pos"][:n_used]
        h_ground = np.asarray(terrain.height(pos[:, 0], pos[:, 1]))
        rpos = L["rpos"][:n_used]
        rpos[:, 2] = np.asarray(terrain.height(rpos[:, 0], rpos[:, 1])) + plan.height_agl
        rs = self.reference.sample(Lt)
        rtk_a = np.array(rtk_log, dtype=np.float64).reshape(-1, 6)
        rf_a = np.array(rf_log, dtype=np.float64).reshape(-1, 3)
        return FlightLog(
            t=Lt, pos_enu=pos, vel_enu=L["vel"][:n_used], q_body_to_enu=Lq[:n_used],
            angvel_body=L["angvel"][:n_used], wind_enu=L["wind"][:n_used], est_pos_enu=L["epos"][:n_used],
            est_vel_enu=L["evel"][:n_used], est_q_body_to_enu=Leq[:n_used], est_height_agl=Leh[:n_used],
            height_agl_true=pos[:, 2] - h_ground, ref_pos_enu=rpos, ref_vel_enu=L["rvel"][:n_used],
            thrust=Lth[:n_used], sweep=rs.sweep, direction=rs.direction,
            rtk_t_meas=rtk_a[:, 0], rtk_t_avail=rtk_a[:, 1], rtk_pos_enu=rtk_a[:, 2:5],
            rtk_quality=rtk_a[:, 5].astype(np.int8), rf_t=rf_a[:, 0], rf_range=rf_a[:, 1], rf_height=rf_a[:, 2],
            rtk_lever_body=self._rtk_body.copy(), rangefinder_lever_body=self._rf_body.copy(),
            planned_height_agl=plan.height_agl, planned_speed=plan.speed,
            meta={"seed": self.seed, "airframe": af.name, "control_rate_hz": 1.0 / dt,
                  "physics_dt": float(m.opt.timestep), "substeps": self.substeps, "wall_seconds": wall,
                  "fly_on_truth": truth_mode, "scheme": plan.scheme, "heading": self.reference.heading})


def fly_survey(plan: SurveyPlan, *, terrain: Terrain, wind: Any, rtk: Any, rangefinder: Any, imu: Any,
               geometry: ArrayGeometry, seed: int, control_rate_hz: float = 100.0, log_rate_hz: float = 50.0,
               progress: Callable[[float, float], None] | None = None, **kwargs: Any) -> FlightLog:
    """Fly `plan` over `terrain` in the configured wind with the configured sensors (seeded); rates in Hz."""
    from sim.sense.imu import Imu
    from sim.sense.rangefinder import LaserRangefinder
    from sim.sense.rtk import RtkReceiver
    from sim.wind.wind_field import WindField

    ss = np.random.SeedSequence(int(seed)).spawn(3)
    sim = FlightSimulator(
        plan, terrain=terrain, wind=WindField(wind, seed), rtk=RtkReceiver(rtk, np.random.default_rng(ss[0])),
        rangefinder=LaserRangefinder(rangefinder, np.random.default_rng(ss[1])),
        imu=Imu(imu, np.random.default_rng(ss[2])), geometry=geometry, seed=seed,
        control_rate_hz=control_rate_hz, log_rate_hz=log_rate_hz,
        rangefinder_rate_hz=kwargs.pop("rangefinder_rate_hz", rangefinder.rate_hz), **kwargs)
    return sim.run(progress)
