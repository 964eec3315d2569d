"""The frame conventions of finken.frames, checked against hand-built rotations."""

import numpy as np
import pytest

from finken.frames import (
    body_up_from_quat,
    euler_from_quat,
    euler_from_rotation,
    quat_from_euler,
    rotation_from_quat,
    wrap_degrees,
)


def test_round_trip_of_spec_angles():
    rng = np.random.default_rng(3)
    pitch, roll, yaw = rng.uniform(-80, 80, 200), rng.uniform(-170, 170, 200), rng.uniform(-179, 179, 200)
    q = quat_from_euler(pitch, roll, yaw)
    np.testing.assert_allclose(euler_from_rotation(rotation_from_quat(q)), (pitch, roll, yaw), atol=1e-9)
    np.testing.assert_allclose(euler_from_quat(q), (pitch, roll, yaw), atol=1e-9)


def test_positive_pitch_leans_thrust_toward_the_back():
    # Body +x is the back; nose up (+pitch) tilts the up axis toward +x by the pitch angle.
    up = body_up_from_quat(quat_from_euler(10.0, 0.0, 0.0))
    np.testing.assert_allclose(up, [np.sin(np.radians(10)), 0.0, np.cos(np.radians(10))], atol=1e-12)


def test_positive_roll_leans_thrust_toward_the_right():
    up = body_up_from_quat(quat_from_euler(0.0, 10.0, 0.0))
    np.testing.assert_allclose(up, [0.0, np.sin(np.radians(10)), np.cos(np.radians(10))], atol=1e-12)


def test_yaw_turns_counter_clockwise_seen_from_above():
    R = rotation_from_quat(quat_from_euler(0.0, 0.0, 90.0))
    # The front (body −x) then points along world −y.
    np.testing.assert_allclose(R @ [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], atol=1e-12)


def test_quaternions_are_unit_and_rotations_orthonormal():
    q = quat_from_euler([3.0, -20.0], [45.0, 7.0], [100.0, -60.0])
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0)
    R = rotation_from_quat(q)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)


@pytest.mark.parametrize("angle, wrapped", [(190.0, -170.0), (-180.0, -180.0), (360.0, 0.0), (45.0, 45.0)])
def test_wrap_degrees(angle, wrapped):
    assert wrap_degrees(angle) == pytest.approx(wrapped)
