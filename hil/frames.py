"""Frame conversions at the MAVLink boundary, done once here: local ENU / body FLU inside, NED / FRD on the wire.

ENU (x east, y north, z up) <-> NED (x north, y east, z down) swaps x and y and negates z; the same matrix maps
body FLU (forward, left, up) <-> FRD (forward, right, down) after the body x axis is kept and y, z negated.
Quaternions are (w, x, y, z) and rotate body vectors into the world frame, as everywhere in the project.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # its own inverse
_FLU_FRD = np.diag([1.0, -1.0, -1.0])  # its own inverse


def enu_to_ned(v_enu: np.ndarray) -> np.ndarray:
    """Vector(s) [..., 3] from local ENU to local NED (same units)."""
    v = np.asarray(v_enu, dtype=np.float64)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def ned_to_enu(v_ned: np.ndarray) -> np.ndarray:
    """Vector(s) [..., 3] from local NED to local ENU (same units)."""
    return enu_to_ned(v_ned)  # the swap is an involution


def flu_to_frd(v_flu: np.ndarray) -> np.ndarray:
    """Body vector(s) [..., 3] from FLU to FRD (same units)."""
    v = np.asarray(v_flu, dtype=np.float64)
    return np.stack([v[..., 0], -v[..., 1], -v[..., 2]], axis=-1)


def frd_to_flu(v_frd: np.ndarray) -> np.ndarray:
    """Body vector(s) [..., 3] from FRD to FLU (same units)."""
    return flu_to_frd(v_frd)


def _wxyz(r: Rotation) -> np.ndarray:
    x, y, z, w = r.as_quat()
    q = np.array([w, x, y, z])
    return q if q[0] >= 0 else -q  # one sign for a given rotation


def q_flu_enu_to_frd_ned(q_body_to_enu: np.ndarray) -> np.ndarray:
    """Attitude (w, x, y, z) of body FLU -> ENU as body FRD -> NED, the MAVLink ATTITUDE_QUATERNION convention."""
    w, x, y, z = np.asarray(q_body_to_enu, dtype=np.float64)
    r = Rotation.from_quat([x, y, z, w])
    m = _ENU_NED @ r.as_matrix() @ _FLU_FRD
    return _wxyz(Rotation.from_matrix(m))


def q_frd_ned_to_flu_enu(q_frd_to_ned: np.ndarray) -> np.ndarray:
    """Attitude (w, x, y, z) of body FRD -> NED as body FLU -> ENU (the inverse of q_flu_enu_to_frd_ned)."""
    w, x, y, z = np.asarray(q_frd_to_ned, dtype=np.float64)
    m = _ENU_NED @ Rotation.from_quat([x, y, z, w]).as_matrix() @ _FLU_FRD
    return _wxyz(Rotation.from_matrix(m))


def euler_frd_ned(q_body_to_enu: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] of the FRD body in NED (ZYX Tait-Bryan, yaw clockwise from north), as ATTITUDE."""
    w, x, y, z = q_flu_enu_to_frd_ned(q_body_to_enu)
    yaw, pitch, roll = Rotation.from_quat([x, y, z, w]).as_euler("ZYX")
    return float(roll), float(pitch), float(yaw)


def heading_deg(q_body_to_enu: np.ndarray) -> float:
    """Heading [deg] in [0, 360): the body's forward axis clockwise from north."""
    return float(np.degrees(euler_frd_ned(q_body_to_enu)[2]) % 360.0)
