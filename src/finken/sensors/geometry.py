"""Exact distance primitives for cone and ray proximity sensors, compiled with numba.

A side sensor is a single-nappe cone with apex ``p``, unit axis ``a`` and half-angle
``α`` (passed as ``cos_half = cos α``)::

    C = {x : (x − p)·a ≥ |x − p| cos α}.

Like V-REP's cone proximity sensors it reports the exact minimum distance from ``p``
to the part of a *solid* obstacle ``S`` that lies inside the cone, ``min |x − p|`` over
``x ∈ S ∩ C``. For a convex ``S`` the set ``S ∩ C`` is convex, so the minimum is unique
and lies either at the unconstrained closest point of ``S`` (if that is inside ``C``)
or on the cone's surface, i.e. on one of its generatrices (rays ``p + t·g`` with
``g·a = cos α``); the closed forms below follow from that.

Each formula exists once, as a scalar kernel (``@numba.njit``) on one sensor and one
obstacle: :func:`cone_sphere`, :func:`cone_halfspace`, :func:`cone_box`,
:func:`ray_sphere`, :func:`ray_halfspace`, :func:`ray_box`. They take the obstacle
relative to the apex (3-vectors are tuples of floats, ``sin_half = sqrt(1 − cos²α)``)
and are what :mod:`finken.sensors.proximity` compiles into its sensing loops; they
can also be called from Python with floats and tuples.

The array-level functions (``cone_sphere_distance`` and friends) take K rows at once
(arguments broadcast against each other; vectors on the last axis) and run a compiled
loop over the rows that calls the kernels. They return a (K,) float array with
``np.inf`` where the obstacle does not meet the cone or ray. A sensor whose apex is
inside (or on) the solid reads 0. The caller applies the sensor's range. Axes and
directions must be unit vectors. Degenerate inputs (axis parallel to a face, a line
parallel to a generatrix, apex on a face plane) give finite results or ``inf``, never
NaN, warnings or exceptions: the kernels use IEEE arithmetic (numba's ``numpy`` error
model, so ``x / 0`` is ``±inf`` rather than a ``ZeroDivisionError``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from ..compiled import kernel, small_kernel

__all__ = [
    "cone_box",
    "cone_box_distance",
    "cone_halfspace",
    "cone_halfspace_distance",
    "cone_sphere",
    "cone_sphere_distance",
    "ray_box",
    "ray_box_distance",
    "ray_halfspace",
    "ray_halfspace_distance",
    "ray_sphere",
    "ray_sphere_distance",
]


#: Relative tolerance of "inside the cone" tests on computed candidate points: round-off
#: must not reject a point that lies on the cone's surface by construction.
_CONE_RTOL = 1e-12
#: Absolute tolerance (m) of "inside the rectangle / segment" tests, same reason.
_ATOL = 1e-9

_INF = math.inf


# --------------------------------------------------------------------------- spheres


@small_kernel
def cone_sphere(dist, proj, cos_half, sin_half, radius):  # pragma: no cover - compiled
    """Cone–solid-sphere distance from the centre's distance and its projection on the axis.

    ``dist = |c − p|`` and ``proj = (c − p)·a``. This is the whole closed form; callers
    that already have the centre in the sensor's frame (the body frame) need no world
    vectors. If the angle β between axis and centre direction is ≤ α the nearest
    point is on the line to the centre: ``|d| − r``. Otherwise it lies on the generatrix
    at angle α in the plane of ``a`` and ``d`` (the one maximising ``g·d``, and the ray
    entry distance decreases as ``g·d`` grows): the ray's first entry into the sphere,
    if it meets it.
    """
    if dist <= radius:
        return 0.0  # the apex is inside the sphere
    if proj >= cos_half * dist:
        return dist - radius  # centre direction inside the cone: along d
    perp = math.sqrt(max(dist * dist - proj * proj, 0.0))  # |d| sin β
    gd = cos_half * proj + sin_half * perp  # g·d = |d| cos(β − α)
    c0 = (dist - radius) * (dist + radius)  # > 0: apex outside the sphere
    disc = gd * gd - c0
    if gd > 0.0 and disc >= 0.0:
        return c0 / (gd + math.sqrt(disc))  # first root of t² − 2 gd t + c0, no cancellation
    return _INF


@small_kernel
def ray_sphere(proj, dist2, radius):  # pragma: no cover - compiled
    """Ray–solid-sphere entry distance from ``proj = (c − o)·u`` and ``dist2 = |c − o|²``."""
    c0 = dist2 - radius * radius
    if c0 <= 0.0:
        return 0.0  # the origin is inside the sphere
    disc = proj * proj - c0
    if proj > 0.0 and disc >= 0.0:
        return c0 / (proj + math.sqrt(disc))
    return _INF


# ------------------------------------------------------------------------ half-spaces


@small_kernel
def cone_halfspace(height, cos_beta, cos_half, sin_half):  # pragma: no cover - compiled
    """Cone–half-space distance from the apex height above the plane and cos β.

    β is the angle between the axis and the plane's inward normal ``−n``. The nearest
    point is the foot of the perpendicular if β ≤ α, else where the generatrix nearest
    to ``−n`` (at angle β − α from it) meets the plane: ``h / cos(max(0, β − α))``;
    inf when even that generatrix does not descend (β − α ≥ 90°).
    """
    if height <= 0.0:
        return 0.0
    if cos_beta >= cos_half:
        return height
    cos_gap = cos_beta * cos_half + math.sqrt(max(0.0, 1.0 - cos_beta * cos_beta)) * sin_half  # cos(β − α)
    if cos_gap > 0.0:
        return height / cos_gap
    return _INF


@small_kernel
def ray_halfspace(height, dn):  # pragma: no cover - compiled
    """Ray–half-space distance from the origin's height above the plane and ``dn = u·n``."""
    if height <= 0.0:
        return 0.0
    if dn < 0.0:
        return height / -dn
    return _INF


# ------------------------------------------------------------------------------ boxes


@kernel
def ray_box(direction, low, high):  # pragma: no cover - compiled
    """Distance t ≥ 0 along a unit ray to a solid axis-aligned box (slab method).

    ``low`` and ``high`` are the box's corners relative to the ray's origin.
    """
    t_near = -_INF
    t_far = _INF
    for k in range(3):
        u = direction[k]
        if u == 0.0:
            # A ray parallel to a slab is inside it for all t or for none (this also
            # avoids the NaN of 0·inf when the origin lies on the slab's plane).
            if low[k] > 0.0 or high[k] < 0.0:
                return _INF
            continue
        inv = 1.0 / u
        t1 = low[k] * inv
        t2 = high[k] * inv
        t_near = max(t_near, min(t1, t2))
        t_far = min(t_far, max(t1, t2))
    if t_near <= t_far and t_far >= 0.0:
        return max(t_near, 0.0)
    return _INF


@kernel
def cone_box(axis, low, high, cos_half, sin_half, limit):  # pragma: no cover - compiled
    """Exact distance from the apex to a solid axis-aligned box inside the cone.

    ``axis`` is the cone's unit axis, ``low`` and ``high`` the box's corners relative to
    the apex. Returns inf early if a lower bound (below) shows the distance exceeds
    ``limit``; pass ``inf`` for the plain distance.

    Let x* minimise |x − p| over the convex set box ∩ cone. If x* is inside the open
    cone the cone constraint is inactive there, so x* is the box's closest point q.
    Otherwise x* lies on the cone's surface and on the box's surface, on a face the
    apex sees (the segment p→x* lies in the cone, so x* is where it first meets the
    box). In a face's relative interior it minimises over plane ∩ cone-surface: the
    point where the generatrix nearest to the face normal meets the plane. On an edge
    (or at a vertex, an edge's end) it is a crossing of the edge line with the
    forward nappe's surface, a root of the line-against-cone quadratic. The
    candidates are therefore

    (i) q, if inside the cone (q = 0 when the apex is in the box);
    (ii) per seen face, the nearest-generatrix point, if inside the face rectangle;
    (iii) per edge, the roots on the segment and on the forward nappe.

    This is "the closest point of edge ∩ cone" of every edge, because clamping the
    apex's projection into that interval lands either on a root or on a point strictly
    inside the cone, which can only be the minimiser if it is q. Every candidate is a
    genuine point of box ∩ cone (up to round-off), so the minimum over them is exact.

    Each seen face's half-space holds the box, so its cone distance (foot or nearest
    generatrix, :func:`cone_halfspace`) bounds the answer from below; the largest such
    bound is the one used against ``limit``. If a face's nearest generatrix does not
    descend towards its plane (cos(β − α) ≤ 0) the cone never enters that half-space
    and the box is not in the cone at all. Where a candidate already attains the bound
    the answer is exact and the edges cannot improve it.
    """
    c2 = cos_half * cos_half
    best = _INF  # squared distances until the end
    bound = 0.0

    # (ii) Seen faces: per axis k the plane x_k = v_k with the apex strictly outside.
    for k in range(3):
        if low[k] > 0.0:
            height = low[k]  # |v_k|
            cos_b = axis[k]  # cos β_k, β_k: angle between a and the face normal
        elif high[k] < 0.0:
            height = -high[k]
            cos_b = -axis[k]
        else:
            continue
        sin_b = math.sqrt(max(0.0, 1.0 - axis[k] * axis[k]))
        g_n = cos_half * cos_b + sin_half * sin_b  # cos(β_k − α) for the nearest generatrix g
        if g_n <= 0.0:
            return _INF
        t = height / g_n
        t2 = t * t
        bound = max(bound, height * height if cos_b >= cos_half else t2)
        if sin_b > 1e-12:
            # Off-plane coordinates of t·g: x_m = f a_m (m ≠ k); x_k = v_k by construction.
            f = t * (cos_half - sin_half * cos_b / sin_b)
            m1 = (k + 1) % 3
            m2 = (k + 2) % 3
            x1 = f * axis[m1]
            x2 = f * axis[m2]
            if (low[m1] - _ATOL <= x1 <= high[m1] + _ATOL) and (low[m2] - _ATOL <= x2 <= high[m2] + _ATOL):
                best = min(best, t2)
    if bound > limit * limit:
        return _INF

    # (i) The box's closest point.
    q_a = 0.0
    q_2 = 0.0
    for k in range(3):
        q = min(max(low[k], 0.0), high[k])
        q_a += q * axis[k]
        q_2 += q * q
    c2_tol = (cos_half - _CONE_RTOL) ** 2
    if q_a >= 0.0 and q_a * q_a >= c2_tol * q_2:
        best = min(best, q_2)

    if best > bound * (1.0 + 1e-12):
        best = min(best, _box_edges(axis, low, high, c2))
    return math.sqrt(best)


@kernel
def _box_edges(axis, low, high, c2):  # pragma: no cover - compiled
    """Smallest squared distance of the 12 edges' crossings with the forward nappe's surface.

    Edge x(s) = b + s e_k, s ∈ [low_k, high_k], b ⊥ e_k, so the apex projects onto its
    line at s = 0 and (a0 + a1 s)² − cos²α (b0 + s²) = 0 with a0 = b·a, a1 = a_k,
    b0 = |b|².
    """
    best = _INF
    for k in range(3):
        i = (k + 1) % 3
        j = (k + 2) % 3
        a1 = axis[k]
        s_lo = low[k] - _ATOL
        s_hi = high[k] + _ATOL
        q2 = a1 * a1 - c2  # 0: the edge is parallel to a generatrix
        for ci in (low[i], high[i]):
            for cj in (low[j], high[j]):
                a0 = ci * axis[i] + cj * axis[j]
                b0 = ci * ci + cj * cj
                q1 = a0 * a1  # half the linear coefficient
                q0 = a0 * a0 - c2 * b0
                disc = q1 * q1 - q2 * q0
                if disc < -1e-12 * (q1 * q1):
                    continue  # no crossing (a tangent edge must not be lost to round-off)
                qq = -(q1 + math.copysign(math.sqrt(max(disc, 0.0)), q1))
                for root in (qq / q2, q0 / qq):  # the stable pair; q2 = 0 leaves the linear root
                    if s_lo <= root <= s_hi and a0 + a1 * root > 0.0:  # on the forward nappe
                        s = min(max(root, s_lo + _ATOL), s_hi - _ATOL)
                        best = min(best, b0 + s * s)
    return best


# ------------------------------------------------------- array-level entry points


def _rows(vectors, scalars):
    """Broadcast the arguments against each other: (shape, [(K, 3) arrays], [(K,) arrays])."""
    vectors = [np.asarray(v, dtype=float) for v in vectors]
    scalars = [np.asarray(s, dtype=float) for s in scalars]
    for v in vectors:
        if v.ndim == 0 or v.shape[-1] != 3:
            raise ValueError(f"expected 3-vectors on the last axis, got shape {v.shape}")
    shape = np.broadcast_shapes(*(v.shape[:-1] for v in vectors), *(s.shape for s in scalars))
    k = math.prod(shape)
    vectors = [np.ascontiguousarray(np.broadcast_to(v, (*shape, 3))).reshape(k, 3) for v in vectors]
    scalars = [np.ascontiguousarray(np.broadcast_to(s, shape)).reshape(k) for s in scalars]
    return shape, vectors, scalars


@small_kernel
def _sin_from_cos(c):  # pragma: no cover - compiled
    return math.sqrt(max(0.0, 1.0 - c * c))


@kernel
def _cone_sphere_rows(apex, axis, cos_half, centers, radii, out):  # pragma: no cover - compiled
    for k in range(out.shape[0]):
        d0, d1, d2 = centers[k, 0] - apex[k, 0], centers[k, 1] - apex[k, 1], centers[k, 2] - apex[k, 2]
        dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        proj = d0 * axis[k, 0] + d1 * axis[k, 1] + d2 * axis[k, 2]
        out[k] = cone_sphere(dist, proj, cos_half[k], _sin_from_cos(cos_half[k]), radii[k])


def cone_sphere_distance(
    apex: ArrayLike, axis: ArrayLike, cos_half: ArrayLike, centers: ArrayLike, radii: ArrayLike
) -> np.ndarray:
    """Exact distance from the cone's apex to solid spheres inside the cone (inf if none)."""
    shape, (p, a, c), (ch, r) = _rows((apex, axis, centers), (cos_half, radii))
    out = np.empty(len(ch))
    _cone_sphere_rows(p, a, ch, c, r, out)
    return out.reshape(shape)


@kernel
def _ray_sphere_rows(origin, direction, centers, radii, out):  # pragma: no cover - compiled
    for k in range(out.shape[0]):
        d0, d1, d2 = centers[k, 0] - origin[k, 0], centers[k, 1] - origin[k, 1], centers[k, 2] - origin[k, 2]
        proj = d0 * direction[k, 0] + d1 * direction[k, 1] + d2 * direction[k, 2]
        out[k] = ray_sphere(proj, d0 * d0 + d1 * d1 + d2 * d2, radii[k])


def ray_sphere_distance(origin: ArrayLike, direction: ArrayLike, centers: ArrayLike, radii: ArrayLike) -> np.ndarray:
    """Distance t ≥ 0 along unit rays to their first point in solid spheres (inf on miss)."""
    shape, (o, u, c), (r,) = _rows((origin, direction, centers), (radii,))
    out = np.empty(len(r))
    _ray_sphere_rows(o, u, c, r, out)
    return out.reshape(shape)


@small_kernel
def _halfspace_frame(point, normal, offset):  # pragma: no cover - compiled
    """Height of ``point`` above the plane ``n·x = offset`` and the unit normal."""
    norm = math.sqrt(normal[0] * normal[0] + normal[1] * normal[1] + normal[2] * normal[2])
    n = (normal[0] / norm, normal[1] / norm, normal[2] / norm)
    height = point[0] * n[0] + point[1] * n[1] + point[2] * n[2] - offset / norm
    return height, n


@kernel
def _cone_halfspace_rows(apex, axis, cos_half, normal, offset, out):  # pragma: no cover - compiled
    for k in range(out.shape[0]):
        height, n = _halfspace_frame(apex[k], normal[k], offset[k])
        cos_beta = -(axis[k, 0] * n[0] + axis[k, 1] * n[1] + axis[k, 2] * n[2])
        out[k] = cone_halfspace(height, cos_beta, cos_half[k], _sin_from_cos(cos_half[k]))


def cone_halfspace_distance(
    apex: ArrayLike, axis: ArrayLike, cos_half: ArrayLike, normal: ArrayLike, offset: ArrayLike
) -> np.ndarray:
    """Exact distance from the apex to the solid half-space ``{x : n·x ≤ offset}`` in the cone."""
    shape, (p, a, n), (ch, off) = _rows((apex, axis, normal), (cos_half, offset))
    out = np.empty(len(ch))
    _cone_halfspace_rows(p, a, ch, n, off, out)
    return out.reshape(shape)


@kernel
def _ray_halfspace_rows(origin, direction, normal, offset, out):  # pragma: no cover - compiled
    for k in range(out.shape[0]):
        height, n = _halfspace_frame(origin[k], normal[k], offset[k])
        dn = direction[k, 0] * n[0] + direction[k, 1] * n[1] + direction[k, 2] * n[2]
        out[k] = ray_halfspace(height, dn)


def ray_halfspace_distance(origin: ArrayLike, direction: ArrayLike, normal: ArrayLike, offset: ArrayLike) -> np.ndarray:
    """Distance t ≥ 0 along unit rays into the half-space ``{x : n·x ≤ offset}`` (inf on miss)."""
    shape, (o, u, n), (off,) = _rows((origin, direction, normal), (offset,))
    out = np.empty(len(off))
    _ray_halfspace_rows(o, u, n, off, out)
    return out.reshape(shape)


@small_kernel
def _relative_box(point, lo, hi):  # pragma: no cover - compiled
    """Corners of the box [lo, hi] relative to ``point``, as two 3-tuples."""
    low = (lo[0] - point[0], lo[1] - point[1], lo[2] - point[2])
    high = (hi[0] - point[0], hi[1] - point[1], hi[2] - point[2])
    return low, high


@kernel
def _ray_box_rows(origin, direction, lo, hi, out):  # pragma: no cover - compiled
    for k in range(out.shape[0]):
        low, high = _relative_box(origin[k], lo[k], hi[k])
        out[k] = ray_box((direction[k, 0], direction[k, 1], direction[k, 2]), low, high)


def ray_box_distance(origin: ArrayLike, direction: ArrayLike, lo: ArrayLike, hi: ArrayLike) -> np.ndarray:
    """Distance t ≥ 0 along unit rays to solid axis-aligned boxes [lo, hi] (slab method)."""
    shape, (o, u, lo_, hi_), _ = _rows((origin, direction, lo, hi), ())
    out = np.empty(len(o))
    _ray_box_rows(o, u, lo_, hi_, out)
    return out.reshape(shape)


@kernel
def _cone_box_rows(apex, axis, cos_half, lo, hi, out):  # pragma: no cover - compiled
    for k in range(out.shape[0]):
        low, high = _relative_box(apex[k], lo[k], hi[k])
        a = (axis[k, 0], axis[k, 1], axis[k, 2])
        out[k] = cone_box(a, low, high, cos_half[k], _sin_from_cos(cos_half[k]), _INF)


def cone_box_distance(
    apex: ArrayLike, axis: ArrayLike, cos_half: ArrayLike, lo: ArrayLike, hi: ArrayLike
) -> np.ndarray:
    """Exact distance from the apex to solid axis-aligned boxes [lo, hi] inside the cone.

    See :func:`cone_box` for the candidate set and why it is complete.
    """
    shape, (p, a, lo_, hi_), (ch,) = _rows((apex, axis, lo, hi), (cos_half,))
    out = np.empty(len(ch))
    _cone_box_rows(p, a, ch, lo_, hi_, out)
    return out.reshape(shape)
