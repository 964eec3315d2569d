"""Exact, vectorized distance primitives for cone and ray proximity sensors.

A side sensor is a single-nappe cone with apex ``p``, unit axis ``a`` and half-angle
``α`` (passed as ``cos_half = cos α``)::

    C = {x : (x − p)·a ≥ |x − p| cos α}.

Like V-REP's cone proximity sensors it reports the exact minimum distance from ``p``
to the part of a *solid* obstacle ``S`` that lies inside the cone, ``min |x − p|`` over
``x ∈ S ∩ C``. For a convex ``S`` the set ``S ∩ C`` is convex, so the minimum is unique
and lies either at the unconstrained closest point of ``S`` (if that is inside ``C``)
or on the cone's surface, i.e. on one of its generatrices (rays ``p + t·g`` with
``g·a = cos α``); the closed forms below follow from that.

Every function takes K rows at once (arguments broadcast against each other; vectors
on the last axis) and returns a (K,) float array with ``np.inf`` where the obstacle
does not meet the cone or ray. A sensor whose apex is inside (or on) the solid reads
0. The caller applies the sensor's range. Axes and directions must be unit vectors.
There are no Python loops over rows; degenerate inputs (axis parallel to a face, a
line parallel to a generatrix, apex on a face plane) give finite results or ``inf``,
never NaN or warnings.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "cone_box_distance",
    "cone_box_distance_local",
    "cone_halfspace_distance",
    "cone_halfspace_distance_local",
    "cone_sphere_distance",
    "cone_sphere_distance_local",
    "ray_box_distance",
    "ray_box_distance_local",
    "ray_halfspace_distance",
    "ray_sphere_distance",
    "ray_sphere_distance_local",
]

#: Relative tolerance of "inside the cone" tests on computed candidate points: round-off
#: must not reject a point that lies on the cone's surface by construction.
_CONE_RTOL = 1e-12
#: Absolute tolerance (m) of "inside the rectangle / segment" tests, same reason.
_ATOL = 1e-9


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", u, v)


def _sin_from_cos(c: np.ndarray) -> np.ndarray:
    return np.sqrt(np.maximum(0.0, 1.0 - c * c))


# --------------------------------------------------------------------------- spheres


def cone_sphere_distance_local(
    dist: ArrayLike, proj: ArrayLike, cos_half: ArrayLike, radii: ArrayLike
) -> np.ndarray:
    """Cone–solid-sphere distance from the centre's distance and its projection on the axis.

    ``dist = |c − p|`` and ``proj = (c − p)·a``. This is the whole closed form; callers
    that already have the centre in the sensor's frame (the body frame) avoid forming
    world vectors. If the angle β between axis and centre direction is ≤ α the nearest
    point is on the line to the centre: ``|d| − r``. Otherwise it lies on the generatrix
    at angle α in the plane of ``a`` and ``d`` (the one maximising ``g·d``, and the ray
    entry distance decreases as ``g·d`` grows): the ray's first entry into the sphere,
    if it meets it.
    """
    dist = np.asarray(dist, dtype=float)
    proj = np.asarray(proj, dtype=float)
    ch = np.asarray(cos_half, dtype=float)
    r = np.asarray(radii, dtype=float)
    shape = np.broadcast_shapes(dist.shape, proj.shape, ch.shape, r.shape)
    if dist.shape != shape or proj.shape != shape:
        dist, proj = (np.broadcast_to(x, shape) for x in (dist, proj))
    out = (dist - r).reshape(-1)  # centre direction inside the cone: along d
    # Most spheres a cone sees have their centre inside it; the rest take the generatrix.
    rest = np.flatnonzero(proj < ch * dist)
    if len(rest):
        dist_r = dist.reshape(-1)[rest]
        proj_r = proj.reshape(-1)[rest]
        r_r = np.broadcast_to(r, shape).reshape(-1)[rest] if r.ndim else r
        ch_r = np.broadcast_to(ch, shape).reshape(-1)[rest] if ch.ndim else ch
        with np.errstate(invalid="ignore", divide="ignore"):
            perp = np.sqrt(np.maximum(dist_r * dist_r - proj_r * proj_r, 0.0))  # |d| sin β
            gd = ch_r * proj_r + np.sqrt(1.0 - ch_r * ch_r) * perp  # g·d = |d| cos(β − α)
            c0 = (dist_r - r_r) * (dist_r + r_r)  # > 0: apex outside the sphere
            disc = gd * gd - c0
            # First root of t² − 2 gd t + c0, without cancellation (NaN if disc < 0).
            out[rest] = np.where((gd > 0.0) & (disc >= 0.0), c0 / (gd + np.sqrt(disc)), np.inf)
    out = out.reshape(shape)
    np.copyto(out, 0.0, where=dist <= r)
    return out


def cone_sphere_distance(
    apex: ArrayLike, axis: ArrayLike, cos_half: ArrayLike, centers: ArrayLike, radii: ArrayLike
) -> np.ndarray:
    """Exact distance from the cone's apex to solid spheres inside the cone (inf if none)."""
    d = np.asarray(centers, dtype=float) - np.asarray(apex, dtype=float)
    a = np.asarray(axis, dtype=float)
    return cone_sphere_distance_local(np.sqrt(_dot(d, d)), _dot(d, a), cos_half, radii)


def ray_sphere_distance_local(proj: ArrayLike, dist2: ArrayLike, radii: ArrayLike) -> np.ndarray:
    """Ray–solid-sphere entry distance from ``proj = (c − o)·u`` and ``dist2 = |c − o|²``."""
    proj = np.asarray(proj, dtype=float)
    c0 = np.asarray(dist2, dtype=float) - np.asarray(radii, dtype=float) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        disc = proj * proj - c0
        out = np.where((proj > 0.0) & (disc >= 0.0), c0 / (proj + np.sqrt(disc)), np.inf)
    np.copyto(out, 0.0, where=c0 <= 0.0)
    return out


def ray_sphere_distance(
    origin: ArrayLike, direction: ArrayLike, centers: ArrayLike, radii: ArrayLike
) -> np.ndarray:
    """Distance t ≥ 0 along unit rays to their first point in solid spheres (inf on miss)."""
    d = np.asarray(centers, dtype=float) - np.asarray(origin, dtype=float)
    return ray_sphere_distance_local(_dot(d, np.asarray(direction, dtype=float)), _dot(d, d), radii)


# ------------------------------------------------------------------------ half-spaces


def cone_halfspace_distance_local(
    height: ArrayLike, cos_beta: ArrayLike, cos_half: ArrayLike
) -> np.ndarray:
    """Cone–half-space distance from the apex height above the plane and cos β.

    β is the angle between the axis and the plane's inward normal ``−n``. The nearest
    point is the foot of the perpendicular if β ≤ α, else where the generatrix nearest
    to ``−n`` (at angle β − α from it) meets the plane: ``h / cos(max(0, β − α))``;
    inf when even that generatrix does not descend (β − α ≥ 90°).
    """
    h = np.asarray(height, dtype=float)
    cb = np.asarray(cos_beta, dtype=float)
    ch = np.asarray(cos_half, dtype=float)
    cg = np.where(cb >= ch, 1.0, cb * ch + _sin_from_cos(cb) * np.sqrt(1.0 - ch * ch))  # cos(β − α)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(cg > 0.0, h / cg, np.inf)
    np.copyto(out, 0.0, where=h <= 0.0)
    return out


def _halfspace_height(origin: ArrayLike, normal: ArrayLike, offset: ArrayLike):
    n = np.asarray(normal, dtype=float)
    norm = np.sqrt(_dot(n, n))
    n = n / norm[..., None]
    h = _dot(np.asarray(origin, dtype=float), n) - np.asarray(offset, dtype=float) / norm
    return n, h


def cone_halfspace_distance(
    apex: ArrayLike, axis: ArrayLike, cos_half: ArrayLike, normal: ArrayLike, offset: ArrayLike
) -> np.ndarray:
    """Exact distance from the apex to the solid half-space ``{x : n·x ≤ offset}`` in the cone."""
    n, h = _halfspace_height(apex, normal, offset)
    return cone_halfspace_distance_local(h, -_dot(np.asarray(axis, dtype=float), n), cos_half)


def ray_halfspace_distance(
    origin: ArrayLike, direction: ArrayLike, normal: ArrayLike, offset: ArrayLike
) -> np.ndarray:
    """Distance t ≥ 0 along unit rays into the half-space ``{x : n·x ≤ offset}`` (inf on miss)."""
    n, h = _halfspace_height(origin, normal, offset)
    dn = _dot(np.asarray(direction, dtype=float), n)
    with np.errstate(all="ignore"):
        out = np.where(dn < 0.0, h / -dn, np.inf)
        out = np.where(h <= 0.0, 0.0, out)
    return out


# ------------------------------------------------------------------------------ boxes


def ray_box_distance(
    origin: ArrayLike, direction: ArrayLike, lo: ArrayLike, hi: ArrayLike
) -> np.ndarray:
    """Distance t ≥ 0 along unit rays to solid axis-aligned boxes [lo, hi] (slab method)."""
    o = np.asarray(origin, dtype=float)
    u = np.asarray(direction, dtype=float)
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    shape = np.broadcast_shapes(o.shape, u.shape, lo.shape, hi.shape)

    def components(x: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.broadcast_to(x, shape).reshape(-1, 3).T)

    t = ray_box_distance_local(components(u), components(lo - o), components(hi - o))
    return t.reshape(shape[:-1])


def ray_box_distance_local(direction_c: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """:func:`ray_box_distance` on components, (3, K): the origin at 0, corners relative to it."""
    with np.errstate(all="ignore"):
        inv = 1.0 / direction_c
        t1 = low * inv
        t2 = high * inv
        t_in = np.minimum(t1, t2)
        t_out = np.maximum(t1, t2)
    parallel = direction_c == 0.0
    if parallel.any():
        # A ray parallel to a slab is inside it for all t or for none (this also
        # replaces the NaN of 0·inf when the origin lies on the slab's plane).
        inside_slab = (low <= 0.0) & (high >= 0.0)
        t_in = np.where(parallel, np.where(inside_slab, -np.inf, np.inf), t_in)
        t_out = np.where(parallel, np.where(inside_slab, np.inf, -np.inf), t_out)
    t_near = np.maximum(np.maximum(t_in[0], t_in[1]), t_in[2])
    t_far = np.minimum(np.minimum(t_out[0], t_out[1]), t_out[2])
    return np.where((t_near <= t_far) & (t_far >= 0.0), np.maximum(t_near, 0.0), np.inf)


def _edge_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edge e of a box runs along axis ``K[e]``; its two fixed coordinates are columns
    ``I[e]`` and ``J[e]`` of the row ``[lo_x lo_y lo_z hi_x hi_y hi_z]``."""
    along, first, second = [], [], []
    for k in range(3):
        i, j = (m for m in range(3) if m != k)
        for ci in (0, 1):
            for cj in (0, 1):
                along.append(k)
                first.append(3 * ci + i)
                second.append(3 * cj + j)
    return np.array(along), np.array(first), np.array(second)


_EDGE_K, _EDGE_I, _EDGE_J = _edge_tables()
_NEXT = np.array([1, 2, 0])
_PREV = np.array([2, 0, 1])


def cone_box_distance(
    apex: ArrayLike, axis: ArrayLike, cos_half: ArrayLike, lo: ArrayLike, hi: ArrayLike
) -> np.ndarray:
    """Exact distance from the apex to solid axis-aligned boxes [lo, hi] inside the cone.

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
    """
    p = np.asarray(apex, dtype=float)
    a = np.asarray(axis, dtype=float)
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    shape = np.broadcast_shapes(p.shape, a.shape, lo.shape, hi.shape)
    A = np.ascontiguousarray(np.broadcast_to(a, shape).reshape(-1, 3).T)
    low = np.ascontiguousarray(np.broadcast_to(lo - p, shape).reshape(-1, 3).T)  # apex at 0
    high = np.ascontiguousarray(np.broadcast_to(hi - p, shape).reshape(-1, 3).T)
    ch = np.asarray(cos_half, dtype=float)
    if ch.ndim:
        ch = np.broadcast_to(ch, shape[:-1]).reshape(-1)
    return cone_box_distance_local(A, low, high, ch).reshape(shape[:-1])


def cone_box_distance_local(
    axis_c: np.ndarray, low: np.ndarray, high: np.ndarray, cos_half: ArrayLike
) -> np.ndarray:
    """:func:`cone_box_distance` on components: the apex at the origin.

    ``axis_c``, ``low`` and ``high`` are (3, K): the axis and the box corners relative
    to the apex, one row per coordinate. Working on components keeps every reduction
    over faces or edges along the first axis (fast) rather than a short last axis
    (slow), and lets callers that already hold components skip the transposes.
    """
    A = axis_c
    ch = np.asarray(cos_half, dtype=float)
    c2 = ch * ch
    sh = np.sqrt(1.0 - c2)
    c2_tol = (ch - _CONE_RTOL) ** 2

    with np.errstate(all="ignore"):
        # (i) The box's closest point; squared distances until the end.
        q = np.minimum(np.maximum(low, 0.0), high)
        q_a = (q * A).sum(axis=0)
        q_2 = (q * q).sum(axis=0)
        best = np.where((q_a >= 0.0) & (q_a * q_a >= c2_tol * q_2), q_2, np.inf)

        # (ii) Seen faces: per axis k the plane x_k = v_k with the apex strictly outside.
        seen_lo = low > 0.0
        seen = seen_lo | (high < 0.0)
        height = np.where(seen_lo, low, -high)  # |v_k|
        cos_b = np.where(seen_lo, A, -A)  # cos β_k, β_k: angle between a and the face normal
        sin_b = np.sqrt(np.maximum(0.0, 1.0 - A * A))
        g_n = ch * cos_b + sh * sin_b  # cos(β_k − α) for the nearest generatrix g
        t = height / g_n
        # Off-plane coordinates of t·g: x_m = f_k a_m (m ≠ k); x_k = v_k by construction.
        f = t * (ch - sh * cos_b / sin_b)
        ok = seen & (sin_b > 1e-12) & (g_n > 0.0)
        for m in (_NEXT, _PREV):  # the two other coordinates of face k: (k + 1, k + 2) mod 3
            x = f * A[m]
            ok &= (x >= low[m] - _ATOL) & (x <= high[m] + _ATOL)
        t2 = t * t
        best = np.minimum(best, np.where(ok, t2, np.inf).min(axis=0))

        # Each seen face's half-space holds the box, so its cone distance (foot or
        # nearest generatrix) bounds the answer from below. Where a candidate already
        # attains the bound the answer is exact and the edges cannot improve it.
        bound = np.where(seen, np.where(cos_b >= ch, height * height, t2), 0.0).max(axis=0)
        todo = np.flatnonzero(best > bound * (1.0 + 1e-12))
        if len(todo):
            c2_todo = c2[todo] if c2.ndim else c2
            edge = _box_edges(A[:, todo], low[:, todo], high[:, todo], c2_todo)
            best[todo] = np.minimum(best[todo], edge)
    return np.sqrt(best)


def _box_edges(A: np.ndarray, low: np.ndarray, high: np.ndarray, c2) -> np.ndarray:
    """Smallest squared distance of the 12 edges' crossings with the forward nappe's surface.

    Edge x(s) = b + s e_k, s ∈ [low_k, high_k], b ⊥ e_k, so the apex projects onto its
    line at s = 0 and (a0 + a1 s)² − cos²α (b0 + s²) = 0 with a0 = b·a, a1 = a_k,
    b0 = |b|². Inputs are components, (3, K); the result is (K,).
    """
    corners = np.concatenate([low, high])  # (6, K)
    corners_a = corners * np.concatenate([A, A])
    corners_2 = corners * corners
    a0 = corners_a[_EDGE_I] + corners_a[_EDGE_J]  # (12, K)
    b0 = corners_2[_EDGE_I] + corners_2[_EDGE_J]
    a1 = A[_EDGE_K]
    s_lo = low[_EDGE_K] - _ATOL
    s_hi = high[_EDGE_K] + _ATOL
    q2 = a1 * a1 - c2  # 0: the edge is parallel to a generatrix
    q1 = a0 * a1  # half the linear coefficient
    q0 = a0 * a0 - c2 * b0
    disc = q1 * q1 - q2 * q0
    real = disc >= -1e-12 * (q1 * q1)  # a tangent edge must not be lost to round-off
    qq = -(q1 + np.copysign(np.sqrt(np.maximum(disc, 0.0)), q1))
    edge = []
    for root in (qq / q2, q0 / qq):  # the stable pair; q2 = 0 leaves the linear root
        ok = real & (root >= s_lo) & (root <= s_hi) & (a0 + a1 * root > 0.0)  # forward nappe
        s = np.minimum(np.maximum(root, s_lo + _ATOL), s_hi - _ATOL)
        edge.append(np.where(ok, b0 + s * s, np.inf))
    return np.minimum(edge[0], edge[1]).min(axis=0)
