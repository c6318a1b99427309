"""ENU/FLU <-> NED/FRD at the MAVLink boundary, against hand-worked cases."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hil.frames import (enu_to_ned, euler_frd_ned, flu_to_frd, frd_to_flu, heading_deg, ned_to_enu,
                        q_flu_enu_to_frd_ned, q_frd_ned_to_flu_enu)


def q_yaw_enu(deg: float) -> np.ndarray:
    """FLU -> ENU for a level body whose nose points `deg` counter-clockwise from east."""
    h = math.radians(deg) / 2
    return np.array([math.cos(h), 0.0, 0.0, math.sin(h)])


def test_vectors():
    assert np.array_equal(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    assert np.array_equal(ned_to_enu(enu_to_ned([[1.0, 2.0, 3.0]] * 2)), [[1.0, 2.0, 3.0]] * 2)
    assert np.array_equal(flu_to_frd([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])
    assert np.array_equal(frd_to_flu(flu_to_frd([1.0, 2.0, 3.0])), [1.0, 2.0, 3.0])


@pytest.mark.parametrize("enu_yaw, heading", [(90.0, 0.0), (0.0, 90.0), (-90.0, 180.0), (180.0, 270.0)])
def test_level_headings(enu_yaw, heading):
    q = q_yaw_enu(enu_yaw)
    assert heading_deg(q) == pytest.approx(heading, abs=1e-9)
    roll, pitch, _ = euler_frd_ned(q)
    assert roll == pytest.approx(0.0, abs=1e-12) and pitch == pytest.approx(0.0, abs=1e-12)
    if heading == 0.0:
        assert np.allclose(q_flu_enu_to_frd_ned(q), [1.0, 0.0, 0.0, 0.0])  # north, level: identity in NED


def test_nose_up_is_positive_pitch_and_right_wing_down_positive_roll():
    # nose north, pitched 10 deg up: in ENU a rotation about body y (left) by -10 deg tips the nose up
    q = q_yaw_enu(90.0)
    up = Rotation.from_quat([q[1], q[2], q[3], q[0]]) * Rotation.from_euler("y", -10, degrees=True)
    x, y, z, w = up.as_quat()
    roll, pitch, yaw = euler_frd_ned(np.array([w, x, y, z]))
    assert math.degrees(pitch) == pytest.approx(10.0) and roll == pytest.approx(0.0, abs=1e-9)
    right_down = Rotation.from_quat([q[1], q[2], q[3], q[0]]) * Rotation.from_euler("x", 5, degrees=True)  # left wing up
    x, y, z, w = right_down.as_quat()
    assert math.degrees(euler_frd_ned(np.array([w, x, y, z]))[0]) == pytest.approx(5.0)


def test_quaternion_round_trip_and_vector_consistency():
    rng = np.random.default_rng(0)
    for r in Rotation.random(20, random_state=rng):
        x, y, z, w = r.as_quat()
        q = np.array([w, x, y, z])
        q2 = q_frd_ned_to_flu_enu(q_flu_enu_to_frd_ned(q))
        assert np.allclose(q2, q) or np.allclose(q2, -q)
        v_flu = rng.normal(size=3)
        w2, x2, y2, z2 = q_flu_enu_to_frd_ned(q)
        v_ned = Rotation.from_quat([x2, y2, z2, w2]).apply(flu_to_frd(v_flu))
        assert np.allclose(v_ned, enu_to_ned(r.apply(v_flu)))
