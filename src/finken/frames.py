"""Frames and sign conventions, written down once.

World frame
    Right-handed, z up, origin at the centre of the floor. The floor is the plane
    z = 0; the room's walls are parallel to the x and y axes.

Finken (body) frame, the spec's "relative" frame
    Origin at the finken's centre of mass; **front is −x, back is +x, left is −y,
    right is +y, up is +z** (right-handed). The side sensors look along −x (front),
    +x (back), −y (left) and +y (right); the bottom sensor looks along −z.

Orientation (degrees at every public interface, as in the spec)
    ``R = Rz(yaw) · Ry(pitch) · Rx(−roll)`` maps body to world coordinates.

    * yaw   — heading, counter-clockwise seen from above; yaw = 0 puts the body axes
      on the world axes (front toward world −x).
    * pitch — nose (front) up is positive. Thrust then leans toward the back, so a
      positive pitch accelerates the finken toward **+x of its own frame** (back).
    * roll  — right side down is positive, so a positive roll accelerates the finken
      toward **+y of its own frame** (right).

    These are exactly the directions the spec's behaviour assumes: an error in x
    (target behind, +x) is answered by a positive pitch, an error in y (target to
    the right, +y) by a positive roll.

Quaternions follow MuJoCo: (w, x, y, z), body to world.
"""

from __future__ import annotations

import math

import numpy as np

from .compiled import kernel, small_kernel

#: Unit axes of the four side sensors and the bottom sensor in the body frame.
SENSOR_NAMES = ("front", "back", "left", "right", "bottom")
SENSOR_AXES_BODY = np.array(
    [
        [-1.0, 0.0, 0.0],  # front
        [1.0, 0.0, 0.0],  # back
        [0.0, -1.0, 0.0],  # left
        [0.0, 1.0, 0.0],  # right
        [0.0, 0.0, -1.0],  # bottom
    ]
)


def quat_from_euler(pitch_deg, roll_deg, yaw_deg) -> np.ndarray:
    """Quaternions (..., 4) for spec angles in degrees: q = qz(yaw)·qy(pitch)·qx(−roll)."""
    p = np.radians(np.asarray(pitch_deg, dtype=float)) / 2
    r = -np.radians(np.asarray(roll_deg, dtype=float)) / 2
    y = np.radians(np.asarray(yaw_deg, dtype=float)) / 2
    cp, sp, cr, sr, cy, sy = np.cos(p), np.sin(p), np.cos(r), np.sin(r), np.cos(y), np.sin(y)
    return np.stack(
        [
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        ],
        axis=-1,
    )


def rotation_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3), body to world, from (..., 4) unit quaternions."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def euler_from_rotation(R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Spec angles (pitch, roll, yaw) in degrees from rotation matrices (..., 3, 3)."""
    pitch = np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0))
    roll = -np.arctan2(R[..., 2, 1], R[..., 2, 2])
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.degrees(pitch), np.degrees(roll), np.degrees(yaw)


def euler_from_quat(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Spec angles (pitch, roll, yaw) in degrees straight from (..., 4) unit quaternions.

    The same entries of R as :func:`euler_from_rotation`, without building R. The
    arguments of arcsin and arctan2 come from one compiled pass (:func:`euler_row`);
    numpy's arcsin and arctan2 (whose last bits differ from the C library's) then
    give the angles (:func:`finish_euler`).
    """
    q = np.asarray(q, dtype=float)
    shape = q.shape[:-1]
    angles, ratios = euler_buffers(math.prod(shape))
    _euler_arguments(np.ascontiguousarray(q.reshape(-1, 4)), angles, ratios)
    finish_euler(angles, ratios)
    return angles[0].reshape(shape), angles[1].reshape(shape), angles[2].reshape(shape)


def euler_buffers(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Room for n angles (3, n) and their arctan2 arguments (2, 2, n), for :func:`euler_row`."""
    return np.empty((3, n)), np.empty((2, 2, n))


@small_kernel
def euler_row(q, k, angles, ratios, out):  # pragma: no cover - compiled
    """Write the arguments of quaternion row k of ``q`` into column ``out`` of :func:`euler_buffers`'s arrays.

    sin(pitch) clipped to [−1, 1] into ``angles[0]``; the arctan2 numerators and
    denominators of roll (before its negation) and yaw into ``ratios``.
    """
    w, x, y, z = q[k, 0], q[k, 1], q[k, 2], q[k, 3]
    s = -2 * (x * z - w * y)
    if s < -1.0:
        s = -1.0
    elif s > 1.0:
        s = 1.0
    angles[0, out] = s
    ratios[0, 0, out] = 2 * (y * z + w * x)
    ratios[1, 0, out] = 1 - 2 * (x * x + y * y)
    ratios[0, 1, out] = 2 * (x * y + w * z)
    ratios[1, 1, out] = 1 - 2 * (y * y + z * z)


#: Radians to degrees (as ``np.degrees``) for pitch, roll, yaw; roll's sign turned with it:
#: (−x)·c and x·(−c) are the same IEEE product, so one multiply does both, bit for bit
#: (only a NaN roll — a diverged world — keeps its sign bit).
_TO_DEGREES = np.array([[180.0 / math.pi], [-180.0 / math.pi], [180.0 / math.pi]])


def finish_euler(angles: np.ndarray, ratios: np.ndarray) -> None:
    """Turn what :func:`euler_row` wrote into pitch, roll, yaw (the rows of ``angles``), in degrees.

    numpy's arcsin and arctan2 (not numba's): on CPUs with AVX-512 numpy uses SVML, whose
    results differ from libm's in the last bit for about one value in twelve, and the
    trajectories are numpy's.
    """
    np.arcsin(angles[0], out=angles[0])
    np.arctan2(ratios[0], ratios[1], out=angles[1:])
    np.multiply(angles, _TO_DEGREES, out=angles)


@kernel
def _euler_arguments(q, angles, ratios):  # pragma: no cover - compiled
    for k in range(q.shape[0]):
        euler_row(q, k, angles, ratios, k)


def body_up_from_quat(q: np.ndarray) -> np.ndarray:
    """The body's +z axis in world coordinates (..., 3): the direction of thrust."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=-1)


def wrap_degrees(angle):
    """Wrap angles to [−180, 180)."""
    return (np.asarray(angle) + 180.0) % 360.0 - 180.0
