"""V-REP 3's orientations, 3 × 4 matrices and vectors, on arrays.

Euler angles
    V-REP's (α, β, γ) give ``R = Rx(α)·Ry(β)·Rz(γ)`` ("α about the object's own x,
    then β about its own y, then γ about its own z"); back from a matrix
    ``β = asin(m02)``, ``α = atan2(−m12, m22)``, ``γ = atan2(−m01, m00)``, and, where
    ``|m02| ≥ 0.999995`` (β within 0.18° of ±90°), ``α = 0``, ``γ = atan2(m10, m11)``.
    The spec's pitch, roll and yaw (:mod:`finken.frames`) are z-y-x angles instead;
    the x-y-z angles of the *inverse* rotation are the negated z-y-x ones, so the
    world's orientation seen from a finken's ``SimFinken_base`` is (roll, −pitch,
    −yaw) in radians — exactly, with the same ``asin``/``atan2`` numpy computes the
    simulation's angles with.

Matrices
    12 numbers, row-major 3 × 4: ``[r00 r01 r02 tx  r10 r11 r12 ty  r20 r21 r22 tz]``
    (so Lua's ``m[4], m[8], m[12]`` are the translation). ``simMultiplyVector(m, v)``
    is ``R·v + t`` — translation included.

Everything works on stacks (``(..., 3, 3)``, ``(..., 3)``, ``(..., 12)``) so a whole
swarm's objects are converted in one call.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "GIMBAL_LIMIT",
    "euler_from_rotation",
    "euler_of",
    "invert_pose",
    "matrix_from_pose",
    "pose_from_matrix",
    "quaternion_from_rotation",
    "rotation_from_euler",
]

#: Beyond this |m02| V-REP takes α = 0 (gimbal lock).
GIMBAL_LIMIT = 0.999995


def rotation_from_euler(angles) -> np.ndarray:
    """R (..., 3, 3) = Rx(α)·Ry(β)·Rz(γ) from V-REP Euler angles (..., 3) in radians."""
    a = np.asarray(angles, dtype=np.float64)
    ca, sa = np.cos(a[..., 0]), np.sin(a[..., 0])
    cb, sb = np.cos(a[..., 1]), np.sin(a[..., 1])
    cg, sg = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack(
        [
            np.stack([cb * cg, -cb * sg, sb], -1),
            np.stack([sa * sb * cg + ca * sg, -sa * sb * sg + ca * cg, -sa * cb], -1),
            np.stack([-ca * sb * cg + sa * sg, ca * sb * sg + sa * cg, ca * cb], -1),
        ],
        axis=-2,
    )


def euler_from_rotation(R) -> np.ndarray:
    """V-REP Euler angles (..., 3) in radians from R (..., 3, 3), with V-REP's gimbal rule."""
    R = np.asarray(R, dtype=np.float64)
    m02 = np.clip(R[..., 0, 2], -1.0, 1.0)
    beta = np.arcsin(m02)
    locked = np.abs(m02) >= GIMBAL_LIMIT
    alpha = np.where(locked, 0.0, np.arctan2(-R[..., 1, 2], R[..., 2, 2]))
    gamma = np.where(locked, np.arctan2(R[..., 1, 0], R[..., 1, 1]), np.arctan2(-R[..., 0, 1], R[..., 0, 0]))
    return np.stack([alpha, beta, gamma], axis=-1)


def euler_of(R) -> tuple[float, float, float]:
    """:func:`euler_from_rotation` of one matrix, as floats (numpy's scalar ufuncs: the same bits)."""
    m02 = min(1.0, max(-1.0, float(R[0][2])))
    beta = float(np.arcsin(np.float64(m02)))
    if abs(m02) >= GIMBAL_LIMIT:
        return 0.0, beta, float(np.arctan2(np.float64(R[1][0]), np.float64(R[1][1])))
    alpha = float(np.arctan2(np.float64(-R[1][2]), np.float64(R[2][2])))
    return alpha, beta, float(np.arctan2(np.float64(-R[0][1]), np.float64(R[0][0])))


def matrix_from_pose(R, t) -> np.ndarray:
    """The 12 numbers (..., 12) of rotation (..., 3, 3) and translation (..., 3)."""
    R, t = np.asarray(R, dtype=np.float64), np.asarray(t, dtype=np.float64)
    return np.concatenate([R, t[..., :, None]], axis=-1).reshape(*R.shape[:-2], 12)


def pose_from_matrix(m) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (..., 3, 3) and translation (..., 3) from 12 numbers (..., 12)."""
    m = np.asarray(m, dtype=np.float64).reshape(*np.shape(m)[:-1], 3, 4)
    return m[..., :3], m[..., 3]


def invert_pose(R, t) -> tuple[np.ndarray, np.ndarray]:
    """The inverse transform: (Rᵀ, −Rᵀ·t)."""
    R, t = np.asarray(R, dtype=np.float64), np.asarray(t, dtype=np.float64)
    Rt = np.swapaxes(R, -1, -2)
    return Rt, -np.einsum("...ij,...j->...i", Rt, t)


def quaternion_from_rotation(R) -> np.ndarray:
    """Unit quaternions (..., 4) in V-REP's order (x, y, z, w) from rotations (..., 3, 3).

    From the largest of w, x, y, z (the numerically safe branch), then w ≥ 0.
    """
    R = np.asarray(R, dtype=np.float64)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    d21, d02, d10 = R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]
    s21, s02, s10 = R[..., 2, 1] + R[..., 1, 2], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 0] + R[..., 0, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        cases = []
        four = 2.0 * np.sqrt(np.maximum(1e-300, 1.0 + m00 + m11 + m22))  # 4w
        cases.append(np.stack([d21 / four, d02 / four, d10 / four, four / 4], -1))
        four = 2.0 * np.sqrt(np.maximum(1e-300, 1.0 + m00 - m11 - m22))  # 4x
        cases.append(np.stack([four / 4, s10 / four, s02 / four, d21 / four], -1))
        four = 2.0 * np.sqrt(np.maximum(1e-300, 1.0 - m00 + m11 - m22))  # 4y
        cases.append(np.stack([s10 / four, four / 4, s21 / four, d02 / four], -1))
        four = 2.0 * np.sqrt(np.maximum(1e-300, 1.0 - m00 - m11 + m22))  # 4z
        cases.append(np.stack([s02 / four, s21 / four, four / 4, d10 / four], -1))
    pick = np.argmax(np.stack([m00 + m11 + m22, m00, m11, m22], -1), axis=-1)
    q = np.take_along_axis(np.stack(cases, -2), pick[..., None, None], axis=-2)[..., 0, :]
    return np.where(q[..., 3:4] < 0, -q, q)
