"""Where a proximity sensor's reading lies: the detected point and the surface normal, on arrays.

Our sensors (:mod:`finken.sensors.proximity`) give each sensor's exact distance and
what it hit (floor, wall box, another finken's sphere); V-REP's
``simReadProximitySensor`` also returns the detected point and the surface's normal.
For a convex obstacle the nearest point inside a cone lies either at the
obstacle's own nearest point (if that is inside the cone) or on the cone's surface,
on the generatrix nearest to it (:mod:`finken.sensors.geometry`). So:

* bottom ray: the point is ``distance`` along the axis;
* floor (a half-space): its foot point below the apex if the cone contains the
  straight-down direction, else ``distance`` along the generatrix toward it;
  normal +z;
* another finken (a sphere): toward its centre if the cone contains that direction,
  else along the generatrix toward it; normal from the centre;
* wall (a box): the box's nearest point if inside the cone, else the same half-space
  rule for each face that faces the apex, kept where it lies on the face and
  matches the reading; normal the face's. Where none matches (the cone meets an
  edge or corner first) the point is ``distance`` along the generatrix toward the
  box's nearest point and the normal points from that nearest point to the apex —
  the distance stays exact, the direction is then approximate;
* a reading of nothing that is still a number (a sonar model's ``no_echo =
  "max_range"``: what the real sensor's register holds): ``distance`` along the
  axis, normal toward the sensor.

With a sensor model (:mod:`finken.sensors.models`) the distance is the modelled one
(noise, rounding, a ping's latency) and the rules above place it in the direction of
what the ping measured: the distance is the sensor's, the direction approximate.

All points are at the reported distance from the apex. Shapes: N finkens × 5 sensors.
"""

from __future__ import annotations

import numpy as np

from ..sensors.proximity import HIT_FINKEN, HIT_FLOOR, HIT_NONE, HIT_WALL

__all__ = ["detected_points"]

_MATCH = 1e-9  # m: a candidate point must be this close to the reported distance


def _toward(axis: np.ndarray, direction: np.ndarray, cos_half, sin_half) -> np.ndarray:
    """Unit ``direction`` where the cone around ``axis`` contains it, else the generatrix nearest to it.

    ``cos_half``/``sin_half`` broadcast against the leading axes (cos 1, sin 0: a ray).
    """
    cos_half = np.asarray(cos_half, dtype=np.float64)[..., None]
    sin_half = np.asarray(sin_half, dtype=np.float64)[..., None]
    along = np.sum(direction * axis, axis=-1, keepdims=True)
    across = direction - along * axis
    norm = np.linalg.norm(across, axis=-1, keepdims=True)
    side = np.divide(across, norm, out=np.zeros_like(across), where=norm > 0)
    generatrix = cos_half * axis + sin_half * side
    inside = along >= cos_half * (1.0 - 1e-12)
    return np.where(inside, direction, generatrix)


def _unit(v: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, norm, out=np.zeros_like(v), where=norm > 0)


def detected_points(
    apex: np.ndarray,
    axes: np.ndarray,
    distance: np.ndarray,
    kind: np.ndarray,
    wall: np.ndarray,
    centres: np.ndarray,
    walls_lo: np.ndarray,
    walls_hi: np.ndarray,
    cos_half: float,
    radius: float,
) -> tuple[np.ndarray, np.ndarray]:
    """World points and unit normals (n, 5, 3) of the readings; NaN where nothing was detected.

    ``apex`` (n, 3), ``axes`` (n, 5, 3) unit sensing axes (column 4 the bottom ray),
    ``distance``/``kind`` (n, 5) as the sensors give them, ``wall`` (n, 5) the wall
    box index of wall hits, ``centres`` (n, 5, 3) the centre of the finken hit (any
    value elsewhere).
    """
    n = len(apex)
    sin_half = float(np.sqrt(max(0.0, 1.0 - cos_half * cos_half)))
    cosines = np.array([cos_half] * 4 + [1.0])  # the bottom sensor is a ray
    sines = np.array([sin_half] * 4 + [0.0])
    p = np.broadcast_to(apex[:, None, :], (n, 5, 3))
    d = distance[..., None]
    points = np.full((n, 5, 3), np.nan)
    normals = np.full((n, 5, 3), np.nan)
    up = np.array([0.0, 0.0, 1.0])

    floor = kind == HIT_FLOOR
    direction = _toward(axes, np.broadcast_to(-up, (n, 5, 3)), cosines, sines)
    points[floor] = (p + d * direction)[floor]
    normals[floor] = up

    finken = kind == HIT_FINKEN
    if finken.any():
        direction = _toward(axes, _unit(centres - p), cosines, sines)
        hit = p + d * direction
        points[finken] = hit[finken]
        normals[finken] = _unit(hit - centres)[finken]

    phantom = (kind == HIT_NONE) & ~np.isnan(distance)
    if phantom.any():
        points[phantom] = (p + d * axes)[phantom]
        normals[phantom] = -axes[phantom]

    rows, cols = np.nonzero(kind == HIT_WALL)
    if len(rows):
        points[rows, cols], normals[rows, cols] = _wall_points(
            p[rows, cols], axes[rows, cols], distance[rows, cols], walls_lo[wall[rows, cols]],
            walls_hi[wall[rows, cols]], cosines[cols], sines[cols],
        )  # fmt: skip
    return points, normals


#: The six faces of an axis-aligned box: outward normals (6, 3) and which bound each lies on.
_FACE_NORMALS = np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]], dtype=np.float64)
_FACE_AXIS = np.array([0, 0, 1, 1, 2, 2])
_FACE_HIGH = np.array([False, True, False, True, False, True])


def _wall_points(p, a, d, lo, hi, cos_half, sin_half) -> tuple[np.ndarray, np.ndarray]:
    """Points and normals (k, 3) of k cone (or ray: cos 1) readings on boxes ``lo``–``hi``."""
    k = len(p)
    nearest = np.clip(p, lo, hi)
    toward_nearest = _unit(nearest - p)
    best = p + d[:, None] * _toward(a, toward_nearest, cos_half, sin_half)
    best_normal = _unit(p - nearest)
    inside = np.sum(toward_nearest * a, axis=1) >= cos_half * (1.0 - 1e-12)
    inside &= cos_half < 1.0  # a ray reaches the box's nearest point only along its axis (the faces below)
    error = np.where(inside, np.abs(np.linalg.norm(nearest - p, axis=1) - d), np.inf)
    best = np.where((error <= _MATCH)[:, None], nearest, best)
    # every face at once: (6, k, …)
    plane = np.where(_FACE_HIGH[:, None], hi[:, _FACE_AXIS].T, lo[:, _FACE_AXIS].T)  # (6, k)
    sign = _FACE_NORMALS[np.arange(6), _FACE_AXIS][:, None]  # (6, 1)
    height = sign * (p[:, _FACE_AXIS].T - plane)  # the apex's height above each face's plane
    inward = np.broadcast_to(-_FACE_NORMALS[:, None, :], (6, k, 3))
    direction = _toward(np.broadcast_to(a, (6, k, 3)), inward, cos_half, sin_half)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = height / np.sum(direction * inward, axis=-1)
    candidate = p + t[..., None] * direction  # (6, k, 3)
    within = (candidate >= lo - 1e-9) & (candidate <= hi + 1e-9)
    within[np.arange(6), :, _FACE_AXIS] = True  # on the face's own axis it lies on the plane
    miss = np.where((height > 0) & within.all(axis=-1) & (t > 0), np.abs(t - d), np.inf)
    face = np.argmin(miss, axis=0)
    columns = np.arange(k)
    better = (miss[face, columns] <= _MATCH) & (miss[face, columns] < error)
    best = np.where(better[:, None], candidate[face, columns], best)
    best_normal = np.where(better[:, None], _FACE_NORMALS[face], best_normal)
    return best, best_normal
