"""ArduPilot's motor numbering for quad-X / hexa-X frames, mapped onto our airframe's rotors; PWM -> rotor thrust.

ArduPilot motor tables (`libraries/AP_Motors/AP_MotorsMatrix.cpp`, `setup_quad_matrix` / `setup_hexa_matrix`,
MOTOR_FRAME_TYPE_X): motor k is servo output k (SERVOk_FUNCTION = 32 + k, "Motork"), its arm angle is measured
clockwise from the nose seen from above (body FRD), CCW = propeller turning counter-clockwise seen from above:

    quad X  (FRAME_CLASS 1, FRAME_TYPE 1): M1 +45 CCW, M2 -135 CCW, M3 -45 CW, M4 +135 CW
    hexa X  (FRAME_CLASS 2, FRAME_TYPE 1): M1 +90 CW, M2 -90 CCW, M3 -30 CW, M4 +150 CCW, M5 +30 CCW, M6 -150 CW

Our `Airframe` puts rotor i at azimuth first_rotor_angle_deg + i 360/n counter-clockwise from the nose (body FLU)
with spin +1 (CCW) for even i. The default M600 layout (first rotor at +30 deg, i.e. front-LEFT, CCW) is the
mirror image of ArduPilot's spin pattern (ArduPilot's front-left motor turns CW), so the SITL twin flies the same
airframe with the rotor ring started at the front-RIGHT arm (`ardupilot_airframe`: -45 deg quad, -30 deg hexa);
`motor_map` then matches every ArduPilot motor to the rotor at its position and refuses a spin mismatch (which
would turn ArduPilot's yaw control into positive feedback). Resulting servo channel -> rotor index:

    quad X: (0, 2, 1, 3)        hexa X: (5, 2, 1, 4, 0, 3)

PWM -> thrust: u = clip((pwm - pwm_min) / (pwm_max - pwm_min), 0, 1), thrust = T_max ((1 - e) u + e u^2) with
e = MOT_THST_EXPO (ArduPilot default 0.65): the curve ArduPilot's thrust linearisation inverts, so with the same
expo ArduPilot's demanded thrust is linear in the thrust this model produces (up to MOT_SPIN_MIN/MAX scaling).
The first-order motor lag stays MuJoCo's (the airframe's motor_tau on each rotor actuator).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from sim.flight.airframe import Airframe

CW, CCW = -1, 1  # ArduPilot AP_MOTORS_MATRIX_YAW_FACTOR_CW / _CCW (also our rotor_spin sign convention)


@dataclass(frozen=True)
class ApMotor:
    """One ArduPilot matrix motor: number (1-based = servo output), arm angle [deg cw from nose], yaw factor."""

    number: int
    angle_deg: float
    yaw_factor: int

    @property
    def roll_factor(self) -> float:
        """ArduPilot's roll factor cos(angle + 90 deg) [-] (> 0: motor on the left, pushes roll right)."""
        return math.cos(math.radians(self.angle_deg + 90.0))

    @property
    def pitch_factor(self) -> float:
        """ArduPilot's pitch factor cos(angle) [-] (> 0: motor ahead of the CoM, pushes the nose up)."""
        return math.cos(math.radians(self.angle_deg))


@dataclass(frozen=True)
class ApFrame:
    """An ArduPilot frame: FRAME_CLASS / FRAME_TYPE parameters and its motors in servo order."""

    name: str
    frame_class: int
    frame_type: int
    motors: tuple[ApMotor, ...]
    first_rotor_angle_deg: float  # our Airframe.first_rotor_angle_deg that reproduces the spin pattern [deg]


FRAMES: dict[str, ApFrame] = {
    "quad-x": ApFrame("quad-x", 1, 1, (ApMotor(1, 45.0, CCW), ApMotor(2, -135.0, CCW), ApMotor(3, -45.0, CW),
                                       ApMotor(4, 135.0, CW)), -45.0),
    "hexa-x": ApFrame("hexa-x", 2, 1, (ApMotor(1, 90.0, CW), ApMotor(2, -90.0, CCW), ApMotor(3, -30.0, CW),
                                       ApMotor(4, 150.0, CCW), ApMotor(5, 30.0, CCW), ApMotor(6, -150.0, CW)),
                      -30.0),
}


def ap_frame(name: str) -> ApFrame:
    """The ArduPilot frame named 'quad-x' or 'hexa-x'."""
    try:
        return FRAMES[name]
    except KeyError:
        raise ValueError(f"unknown ArduPilot frame {name!r}; known: {', '.join(FRAMES)}") from None


def ardupilot_airframe(base: Airframe, frame: str) -> Airframe:
    """`base` with the rotor count and ring start of `frame` so its rotors sit and spin as ArduPilot's motors."""
    f = ap_frame(frame)
    return replace(base, n_rotors=len(f.motors), first_rotor_angle_deg=f.first_rotor_angle_deg)


@dataclass(frozen=True)
class MotorMap:
    """Servo channel (0-based) -> rotor index of the airframe, for one ArduPilot frame."""

    frame: ApFrame
    servo_to_rotor: tuple[int, ...]

    @property
    def n_motors(self) -> int:
        """Number of motors [-]."""
        return len(self.servo_to_rotor)


def motor_map(airframe: Airframe, frame: str, tol_deg: float = 1.0) -> MotorMap:
    """Match each ArduPilot motor of `frame` to the rotor at its arm angle; ValueError on a missing rotor or spin."""
    f = ap_frame(frame)
    if airframe.n_rotors != len(f.motors):
        raise ValueError(f"{frame} has {len(f.motors)} motors, the airframe {airframe.n_rotors} rotors")
    pos, spin = airframe.rotor_positions_body(), airframe.rotor_spin()
    az_ccw = np.degrees(np.arctan2(pos[:, 1], pos[:, 0]))  # FLU azimuth, counter-clockwise from the nose
    out = []
    for m in f.motors:
        diff = np.abs((az_ccw + m.angle_deg + 180.0) % 360.0 - 180.0)  # FRD clockwise angle = -FLU azimuth
        i = int(np.argmin(diff))
        if diff[i] > tol_deg:
            raise ValueError(f"no rotor at ArduPilot motor {m.number}'s arm angle {m.angle_deg} deg")
        if int(spin[i]) != m.yaw_factor:
            raise ValueError(f"rotor {i} under ArduPilot motor {m.number} spins {'CCW' if spin[i] > 0 else 'CW'}, "
                             f"ArduPilot expects {'CCW' if m.yaw_factor > 0 else 'CW'} (use ardupilot_airframe)")
        out.append(i)
    if len(set(out)) != len(out):
        raise ValueError(f"two ArduPilot motors on one rotor: {out}")
    return MotorMap(f, tuple(out))


@dataclass(frozen=True)
class PwmMotorModel:
    """ESC + motor steady state: PWM [us] -> normalised command -> thrust fraction (ArduPilot's thrust curve)."""

    pwm_min: float = 1000.0  # MOT_PWM_MIN [us]
    pwm_max: float = 2000.0  # MOT_PWM_MAX [us]
    thrust_expo: float = 0.65  # MOT_THST_EXPO [-]

    def __post_init__(self) -> None:
        if not self.pwm_max > self.pwm_min:
            raise ValueError(f"pwm_max {self.pwm_max} must exceed pwm_min {self.pwm_min}")
        if not 0.0 <= self.thrust_expo <= 1.0:
            raise ValueError(f"thrust_expo must be in [0, 1], got {self.thrust_expo}")

    def command(self, pwm: np.ndarray) -> np.ndarray:
        """Normalised motor command u in [0, 1] [-] from PWM [us] (0 us, an unused output, gives 0)."""
        p = np.asarray(pwm, dtype=np.float64)
        return np.clip((p - self.pwm_min) / (self.pwm_max - self.pwm_min), 0.0, 1.0)

    def thrust_fraction(self, pwm: np.ndarray) -> np.ndarray:
        """Thrust / T_max [-] from PWM [us]: (1 - e) u + e u^2."""
        u = self.command(pwm)
        e = self.thrust_expo
        return (1.0 - e) * u + e * u * u

    def pwm_for_fraction(self, fraction: float) -> float:
        """PWM [us] that gives thrust fraction [-] (inverse of thrust_fraction on [0, 1])."""
        f = min(max(float(fraction), 0.0), 1.0)
        e = self.thrust_expo
        u = f if e == 0.0 else (-(1.0 - e) + math.sqrt((1.0 - e) ** 2 + 4.0 * e * f)) / (2.0 * e)
        return self.pwm_min + u * (self.pwm_max - self.pwm_min)


def rotor_thrust(pwm: Sequence[int], mmap: MotorMap, model: PwmMotorModel, thrust_max: float) -> np.ndarray:
    """Thrust command per rotor [N] (airframe rotor order) from the servo PWM values [us] of ArduPilot."""
    n = mmap.n_motors
    p = np.zeros(n)
    m = min(n, len(pwm))
    p[:m] = np.asarray(pwm[:m], dtype=np.float64)
    out = np.zeros(n)
    out[list(mmap.servo_to_rotor)] = thrust_max * model.thrust_fraction(p)
    return out
