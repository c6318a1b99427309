"""The vehicle ArduPilot SITL flies through its JSON backend: our MuJoCo multirotor driven by servo PWM.

Per servo packet (`ArduPilotJsonPhysics.step`): PWM -> rotor thrust commands (`hil.twin.ardupilot_motors`, the
ArduPilot motor order mapped onto the airframe's rotors) into the MuJoCo rotor actuators (first-order motor lag
there) -> wind at the payload reference point and the aerodynamic wrench (`aero_wrench_kernel` into
`xfrc_applied`, held over the frame, as `sim.flight.flight_core` does) -> MuJoCo stepped n times at dt / n with
n = ceil(dt / physics_dt_max), dt = 1 / frame_rate, so physics time advances by exactly dt per packet. Ground
contact is MuJoCo's, against the terrain (plane or height field, `sim.flight.mjcf`); the downward laser
rangefinder (`sim.sense.rangefinder`) is ray-marched against the same terrain at its own rate.

Outputs (`JsonState`, ArduPilot frames, converted once through `hil.frames`): gyro = body rates FRD; accel_body
= specific force FRD at the hub, the mean over the frame ((v - v_prev) / dt - g, rotated into the body), so at
rest on level ground (0, 0, -g); position = hub NED relative to `origin_enu` (default: where the hub rests on
the ground at the spawn point, so SITL's home is on the ground); velocity = hub NED; attitude (roll, pitch, yaw)
and quaternion FRD -> NED (`hil.frames.q_flu_enu_to_frd_ned`). IMU noise and biases are left to SITL (its SIM_ACC_* / SIM_GYR_* parameters).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Sequence

import mujoco
import numpy as np

from gprsar.radar.array_presets import ArrayGeometry, array_preset
from gprsar.scene import Terrain
from hil.frames import enu_to_ned, flu_to_frd, q_flu_enu_to_frd_ned
from hil.twin.ardupilot_json_protocol import JsonState
from hil.twin.ardupilot_motors import MotorMap, PwmMotorModel, motor_map, rotor_thrust
from sim.flight.aerodynamics import AeroParams, aero_wrench_kernel
from sim.flight.airframe import GRAVITY, Airframe
from sim.flight.estimator import quat_to_rot
from sim.flight.flight_core import WindModel
from sim.flight.mjcf import build_model
from sim.sense.rangefinder import LaserRangefinder

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class PhysicsConfig:
    """Where and how the twin vehicle starts (SI units)."""

    spawn_xy: tuple[float, float] = (0.0, 0.0)  # hub start, ENU [m]
    spawn_height: float = 0.0  # gear above the ground at the start [m]; 0 = standing on it
    heading_deg: float = 0.0  # nose direction, clockwise from north [deg]
    physics_dt_max: float = 0.002  # largest MuJoCo step [s]
    ground_half_extent: float = 50.0  # ground (plane or height field) reaches this far from the spawn point [m]
    hfield_resolution: float = 0.1  # height-field spacing for non-flat terrain [m]
    aero: bool = True  # body/rotor drag and inflow (`aero_wrench_kernel`)
    integrator: str = "implicitfast"

    def __post_init__(self) -> None:
        if not 0.0 < self.physics_dt_max <= 0.01:
            raise ValueError(f"physics_dt_max must be in (0, 0.01] s, got {self.physics_dt_max}")
        if self.spawn_height < 0.0:
            raise ValueError(f"spawn_height must be >= 0 m, got {self.spawn_height}")


def euler_from_q_frd_ned(q: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad], ZYX, of an FRD -> NED quaternion (w, x, y, z), as ArduPilot's to_euler.

    The same angles as `hil.frames.euler_frd_ned` of the ENU/FLU quaternion (a test checks it), without a
    second scipy round trip per frame: the twin answers SITL at up to 1200 Hz.
    """
    w, x, y, z = (float(a) for a in q)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def _gear_rest_height(model: mujoco.MjModel) -> float:
    """Height of the hub above the ground when standing on the landing-gear spheres [m]."""
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "gear0")
    return float(-model.geom_pos[gid][2] + model.geom_size[gid][0])


class ArduPilotJsonPhysics:
    """One vehicle for SITL: MuJoCo multirotor + wind + aerodynamics + rangefinder, stepped per servo packet."""

    def __init__(self, airframe: Airframe, frame: str = "quad-x", *, terrain: Terrain | None = None,
                 wind: WindModel | None = None, rangefinder: LaserRangefinder | None = None,
                 motor: PwmMotorModel | None = None, config: PhysicsConfig | None = None,
                 geometry: ArrayGeometry | None = None) -> None:
        self.airframe, self.terrain = airframe, terrain or Terrain()
        self.mmap: MotorMap = motor_map(airframe, frame)
        self.motor = motor or PwmMotorModel()
        self.config = c = config or PhysicsConfig()
        self.wind, self.rangefinder = wind, rangefinder
        x0, y0 = c.spawn_xy
        g0 = float(self.terrain.height(x0, y0))
        h = c.ground_half_extent
        yaw_enu = math.pi / 2.0 - math.radians(c.heading_deg)
        self.fm = build_model(airframe, geometry or array_preset("array-3x4"), self.terrain,
                              ground_extent=(x0 - h, x0 + h, y0 - h, y0 + h), hfield_resolution=c.hfield_resolution,
                              timestep=c.physics_dt_max, integrator=c.integrator, hub_pos_enu=(x0, y0, g0 + 1.0),
                              yaw=yaw_enu)
        self.m, self.d = self.fm.model, mujoco.MjData(self.fm.model)
        self.rest_height = _gear_rest_height(self.m)  # hub above the ground standing on the gear [m]
        self.origin_enu = np.array([x0, y0, g0 + self.rest_height])
        self.d.qpos[0:3] = self.origin_enu + np.array([0.0, 0.0, c.spawn_height])
        self.aero = AeroParams.from_airframe(airframe)
        self._ref_off = np.array([0.0, 0.0, -airframe.payload_offset])
        self._rf_off = self._ref_off + np.asarray(airframe.rangefinder_body, dtype=np.float64)
        self._xfrc = self.d.xfrc_applied[self.fm.body_airframe]
        self._wrench = np.zeros(6)
        self._rot = np.zeros((3, 3))
        self.d.act[:] = 0.0
        self.d.ctrl[:] = 0.0
        mujoco.mj_forward(self.m, self.d)
        self._vel_prev = np.array(self.d.qvel[0:3])
        self._accel_enu = np.array([0.0, 0.0, 0.0])  # mean acceleration over the last frame [m/s^2]
        self.t = 0.0  # physics time [s]
        self.frames = 0
        self.wind_enu = np.zeros(3)
        self.range_m = math.nan  # last rangefinder reading [m]
        self._range_new = False
        self._nsub, self._dt = 0, 0.0
        self._t_at_dt, self._frames_at_dt = 0.0, 0

    # -- stepping --------------------------------------------------------------------------------------------
    def _set_frame_dt(self, dt: float) -> int:
        """Substeps for a frame of dt [s] (MuJoCo's timestep set to dt / n <= physics_dt_max)."""
        if dt != self._dt:
            self._t_at_dt, self._frames_at_dt = self.t, 0
            n = max(1, math.ceil(dt / self.config.physics_dt_max - 1e-9))
            self.m.opt.timestep = dt / n
            self._nsub, self._dt = n, dt
            logger.info("frame dt %.6g s: %d MuJoCo steps of %.6g s", dt, n, dt / n)
        return self._nsub

    def step(self, pwm: Sequence[int], frame_rate_hz: float) -> None:
        """Advance by one frame of 1 / frame_rate_hz [s] with the servo PWM values [us] held."""
        if not frame_rate_hz > 0:
            raise ValueError(f"frame_rate_hz must be > 0, got {frame_rate_hz}")
        dt = 1.0 / float(frame_rate_hz)
        n = self._set_frame_dt(dt)
        d = self.d
        d.ctrl[:] = rotor_thrust(pwm, self.mmap, self.motor, self.airframe.thrust_max)
        quat_to_rot(d.qpos[3:7], self._rot)
        if self.wind is not None:
            pos_ref = d.qpos[0:3] + self._rot @ self._ref_off
            vel_ref = d.qvel[0:3] + self._rot @ np.cross(d.qvel[3:6], self._ref_off)
            self.wind_enu = np.asarray(self.wind.update(self.t, pos_ref, vel_ref), dtype=np.float64)
        if self.config.aero:
            a = self.aero
            aero_wrench_kernel(self._rot, np.array(d.qvel[0:3]), np.array(d.qvel[3:6]), self.wind_enu, d.act,
                               a.cda, a.rotor_pos_body, a.cop_body, a.com_body, a.rotor_drag_coeff, a.inflow_coeff,
                               a.air_density, self._wrench)
            self._xfrc[:] = self._wrench
        self._vel_prev[:] = d.qvel[0:3]
        mujoco.mj_step(self.m, d, nstep=n)
        self._accel_enu = (d.qvel[0:3] - self._vel_prev) / dt
        self.frames += 1
        self._frames_at_dt += 1
        self.t = self._t_at_dt + self._frames_at_dt * dt  # no summation drift while dt stays the same
        self._sense()

    def _sense(self) -> None:
        """Rangefinder reading when one is due at its rate."""
        self._range_new = False
        if self.rangefinder is None:
            return
        quat_to_rot(self.d.qpos[3:7], self._rot)
        p = self.d.qpos[0:3] + self._rot @ self._rf_off
        r = self.rangefinder.update(self.t, p, np.array(self.d.qpos[3:7]), self.terrain)
        if r is not None:
            self.range_m, self._range_new = float(r), True

    # -- outputs ---------------------------------------------------------------------------------------------
    @property
    def pos_enu(self) -> np.ndarray:
        """Hub position, ENU [m] (a copy)."""
        return np.array(self.d.qpos[0:3])

    @property
    def q_body_to_enu(self) -> np.ndarray:
        """Attitude (w, x, y, z), body FLU -> ENU (a copy)."""
        return np.array(self.d.qpos[3:7])

    @property
    def thrust(self) -> np.ndarray:
        """Rotor thrusts after the motor lag [N], airframe rotor order (a copy)."""
        return np.array(self.d.act)

    def specific_force_body_flu(self) -> np.ndarray:
        """Mean specific force over the last frame at the hub, body FLU [m/s^2]."""
        quat_to_rot(self.d.qpos[3:7], self._rot)
        return self._rot.T @ (self._accel_enu + np.array([0.0, 0.0, GRAVITY]))

    def state(self) -> JsonState:
        """The JSON reply for the current state (ArduPilot frames; rng_1 only when a fresh reading is finite)."""
        d = self.d
        q_ned = q_flu_enu_to_frd_ned(np.array(d.qpos[3:7]))
        rng = (self.range_m,) if (self.rangefinder is not None and self._range_new) else ()
        return JsonState(
            timestamp=self.t,
            gyro=tuple(flu_to_frd(d.qvel[3:6]).tolist()),
            accel_body=tuple(flu_to_frd(self.specific_force_body_flu()).tolist()),
            position=tuple(enu_to_ned(d.qpos[0:3] - self.origin_enu).tolist()),
            velocity=tuple(enu_to_ned(d.qvel[0:3]).tolist()),
            attitude=euler_from_q_frd_ned(q_ned),
            quaternion=tuple(q_ned.tolist()),
            rangefinders=rng)
