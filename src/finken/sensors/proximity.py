"""All proximity sensors of all finkens at once: four side cones and the bottom ray.

Each finken carries the sensors of :data:`finken.frames.SENSOR_AXES_BODY` with their
apex at its origin: four side cones (front, back, left, right; half-angle 45°, range
3 m) and a bottom ray (body −z, range 5 m). Obstacles are the floor (the solid
half-space below ``floor_height``, unbounded because the room's walls enclose it),
the wall boxes and every *other* finken's collision sphere. A reading is the exact
distance to the nearest obstacle point inside the cone (on the ray), NaN when there is
none within range, together with what was hit.

One call does everything with whole arrays, no Python loop over finkens or pairs:

* floor: closed form for all (finken, sensor) cells;
* walls: (finken, wall) pairs culled by the box distance, then (finken, sensor, wall)
  triples by a half-space lower bound, then the exact primitives;
* finkens: candidate pairs from a k-d tree (``query_pairs`` within side range +
  radius, so the cost grows about linearly with n at a fixed density), evaluated in
  the body frame (all pairs for small swarms); the bottom ray of a finken whose ray
  is longer than the side range before it reaches the floor or a wall gets its own
  ball query;
* reduction: per-cell minima with ``np.minimum.at``; a candidate replaces the floor
  only if strictly nearer, and among equal candidates the first wins.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from itertools import chain

import numpy as np
from scipy.spatial import cKDTree

from ..frames import SENSOR_AXES_BODY, SENSOR_NAMES
from .geometry import (
    cone_box_distance_local,
    cone_halfspace_distance_local,
    cone_sphere_distance_local,
    ray_box_distance_local,
    ray_sphere_distance_local,
)

__all__ = ["HIT_FINKEN", "HIT_FLOOR", "HIT_NONE", "HIT_WALL", "ProximitySensors", "RawReadings"]

HIT_NONE, HIT_FLOOR, HIT_WALL, HIT_FINKEN = 0, 1, 2, 3

_N_SENSORS = len(SENSOR_NAMES)
_BOTTOM = SENSOR_NAMES.index("bottom")
_SIDE = np.array([k for k in range(_N_SENSORS) if k != _BOTTOM])
_SIDE_AXES_BODY = SENSOR_AXES_BODY[_SIDE]  # (4, 3)
_BOTTOM_AXIS_BODY = SENSOR_AXES_BODY[_BOTTOM]  # (3,)
_AXES_BODY_ALL = np.ascontiguousarray(SENSOR_AXES_BODY)  # (5, 3)
#: Below this many finkens all pairs are cheaper than building a k-d tree.
_ALL_PAIRS_BELOW = 48


@dataclass
class RawReadings:
    """Readings of all sensors of all finkens, rows in the order of the input positions."""

    distance: np.ndarray  # (n, 5) float, columns frames.SENSOR_NAMES; NaN = nothing detected
    kind: np.ndarray  # (n, 5) int8, one of the HIT_* codes (HIT_NONE where NaN)
    index: np.ndarray  # (n, 5) int64: wall index, row of the other finken, or -1


class ProximitySensors:
    """Exact cone and ray proximity sensors of a swarm in a room of box walls."""

    def __init__(
        self,
        walls_lo: np.ndarray,
        walls_hi: np.ndarray,
        finken_radius: float,
        floor_height: float = 0.0,
        half_angle_deg: float = 45.0,
        side_range: float = 3.0,
        bottom_range: float = 5.0,
    ) -> None:
        lo = np.asarray(walls_lo, dtype=float).reshape(-1, 3)
        hi = np.asarray(walls_hi, dtype=float).reshape(-1, 3)
        if lo.shape != hi.shape:
            raise ValueError(f"walls_lo {lo.shape} and walls_hi {hi.shape} differ in shape")
        if np.any(lo > hi) or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ValueError("every wall box needs finite lo ≤ hi")
        if not 0.0 < half_angle_deg < 90.0:
            raise ValueError(f"half_angle_deg must be in (0, 90), got {half_angle_deg}")
        for name, value in (("finken_radius", finken_radius), ("side_range", side_range),
                            ("bottom_range", bottom_range)):
            if not value >= 0.0:
                raise ValueError(f"{name} must be ≥ 0, got {value}")
        self.walls_lo = lo
        self.walls_hi = hi
        self._lo_t = np.ascontiguousarray(lo.T)  # (3, W)
        self._hi_t = np.ascontiguousarray(hi.T)
        self.finken_radius = float(finken_radius)
        self.floor_height = float(floor_height)
        self.half_angle_deg = float(half_angle_deg)
        self.cos_half = float(np.cos(np.radians(half_angle_deg)))
        self._sin_half = float(np.sin(np.radians(half_angle_deg)))
        self.side_range = float(side_range)
        self.bottom_range = float(bottom_range)
        self._range = np.full(_N_SENSORS, self.side_range)
        self._range[_BOTTOM] = self.bottom_range

    # ------------------------------------------------------------------ public

    def sense(self, positions: np.ndarray, rotations: np.ndarray) -> RawReadings:
        """positions (n,3) world; rotations (n,3,3) body→world (columns are body axes in world)."""
        p = np.ascontiguousarray(positions, dtype=float).reshape(-1, 3)
        rot = np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
        n = len(p)
        if len(rot) != n:
            raise ValueError(f"{n} positions but {len(rot)} rotations")
        # Everything runs on components, (3, n) rather than (n, 3): gathers, arithmetic
        # and the reductions over coordinates then run along contiguous rows.
        # body[m, k, f] is world component k of body axis m of finken f.
        p_t = np.ascontiguousarray(p.T)
        body = np.ascontiguousarray(rot.transpose(2, 1, 0))
        world = np.tensordot(_AXES_BODY_ALL, body, axes=(1, 0))  # (5, 3, n): sensor axes

        # Floor, for every cell (sensor-major while computing). Its readings also bound
        # what walls and finkens must beat.
        h = p_t[2] - self.floor_height
        best = np.empty((_N_SENSORS, n))
        best[_SIDE] = cone_halfspace_distance_local(h, -world[_SIDE, 2], self.cos_half)
        down = -world[_BOTTOM, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            best[_BOTTOM] = np.where(down > 0.0, h / down, np.inf)
        best[_BOTTOM, h <= 0.0] = 0.0
        best[best > self._range[:, None]] = np.inf

        # Candidates from walls and finkens: (cell = sensor·n + row, distance, code) with
        # code = 4·index + kind; distances may exceed the range, the reduction checks.
        cand: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        bottom_len = np.minimum(best[_BOTTOM], self.bottom_range)  # how far the ray can matter
        if len(self.walls_lo) and n:
            bottom_len = self._walls(p_t, world, best, bottom_len, cand)
        if n > 1:
            self._finkens(p, p_t, body, world, bottom_len, cand)

        code = np.where(best < np.inf, 4 * -1 + HIT_FLOOR, 4 * -1 + HIT_NONE)
        if cand:
            self._reduce(best, code, cand, self._range)
        return RawReadings(
            distance=np.ascontiguousarray(np.where(best < np.inf, best, np.nan).T),
            kind=np.ascontiguousarray((code & 3).astype(np.int8).T),
            index=np.ascontiguousarray((code >> 2).T),
        )

    # ----------------------------------------------------------------- internals

    def _walls(self, p_t, world, best, bottom_len, cand) -> np.ndarray:
        """Wall candidates for culled (finken, wall) pairs; returns the tightened ray length."""
        n = p_t.shape[1]
        lo, hi = self._lo_t[:, :, None], self._hi_t[:, :, None]  # (3, W, 1)
        gap = np.maximum(np.maximum(lo - p_t[:, None, :], p_t[:, None, :] - hi), 0.0)
        box_d2 = (gap * gap).sum(axis=0)  # (W, n)

        wi, fi = _split(np.flatnonzero(box_d2 <= self.side_range**2), n)
        m = len(fi)
        if m:
            axes = world[_SIDE][:, :, fi]  # (4, 3, m)
            low = self._lo_t[:, wi] - p_t[:, fi]  # (3, m): box corners relative to the apex
            high = self._hi_t[:, wi] - p_t[:, fi]
            # The half-space behind each face the apex sees holds the box, so its cone
            # distance, height / cos(max(0, β − α)), is a lower bound: keep a cone only
            # if every such bound is within min(range, floor reading).
            height = np.maximum(low, -high)  # ≤ 0: face not seen, no bound
            cos_b = np.where(low > 0.0, axes, -axes)  # (4, 3, m)
            cos_g = np.where(
                cos_b >= self.cos_half,
                1.0,
                self.cos_half * cos_b + self._sin_half * np.sqrt(np.maximum(0.0, 1.0 - cos_b * cos_b)),
            )
            limit = np.minimum(best[_SIDE][:, fi], self.side_range)[:, None, :]  # (4, 1, m)
            ok = (height <= 0.0) | (height <= limit * cos_g)
            k = np.flatnonzero(ok[:, 0] & ok[:, 1] & ok[:, 2])  # over (4, m)
            if len(k):
                s, r = _split(k, m)
                a = axes.transpose(1, 0, 2).reshape(3, -1)[:, k]
                t = cone_box_distance_local(a, low[:, r], high[:, r], self.cos_half)
                cand.append((_SIDE[s] * n + fi[r], t, 4 * wi[r] + HIT_WALL))

        wi, fi = _split(np.flatnonzero(box_d2 <= bottom_len * bottom_len), n)
        if len(fi):
            t = ray_box_distance_local(
                world[_BOTTOM][:, fi], self._lo_t[:, wi] - p_t[:, fi], self._hi_t[:, wi] - p_t[:, fi]
            )
            cand.append((_BOTTOM * n + fi, t, 4 * wi + HIT_WALL))
            bottom_len = bottom_len.copy()
            np.minimum.at(bottom_len, fi, t)
        return bottom_len

    def _pairs(self, p, reach):
        """Unordered pairs (a, b), a < b, closer than `reach`, and the k-d tree if built."""
        n = len(p)
        if n < _ALL_PAIRS_BELOW:
            a, b = _triu(n)
            dd = p[b] - p[a]
            near = np.flatnonzero((dd * dd).sum(axis=1) <= reach * reach)
            return a[near], b[near], None
        tree = cKDTree(p, balanced_tree=False, compact_nodes=False)
        pairs = tree.query_pairs(reach, output_type="ndarray")
        return pairs[:, 0], pairs[:, 1], tree

    def _finkens(self, p, p_t, body, world, bottom_len, cand) -> None:
        """Other finkens' spheres: pair search, then closed forms in the body frame."""
        n = len(p)
        r = self.finken_radius
        a, b, tree = self._pairs(p, self.side_range + r)
        i = np.concatenate([a, b])  # ordered pairs: i senses j
        j = np.concatenate([b, a])
        du = np.take(p_t, b, axis=1) - np.take(p_t, a, axis=1)  # (3, P)
        d2u = (du * du).sum(axis=0)
        d2 = np.concatenate([d2u, d2u])
        dist = np.sqrt(d2)
        d = np.concatenate([du, -du], axis=1)  # (3, 2P): j − i in the world frame
        d_body = np.einsum("mkp,kp->mp", np.take(body, i, axis=2), d)  # Rᵀ d

        # Side cones. A sphere can meet a cone only if d·a + r ≥ cos α (|d| − r).
        proj = _SIDE_AXES_BODY @ d_body  # (4, 2P)
        k = np.flatnonzero(proj >= self.cos_half * (dist - r) - r)
        if len(k):
            s, kp = _split(k, len(i))
            t = cone_sphere_distance_local(dist[kp], proj.ravel()[k], self.cos_half, r)
            cand.append((_SIDE[s] * n + i[kp], t, 4 * j[kp] + HIT_FINKEN))

        # Bottom ray. Pairs within side range + r cover every finken whose ray is no
        # longer than the side range before it meets the floor or a wall; the others
        # (flying high, strongly tilted) get a ball query around their ray's midpoint.
        proj_b = _BOTTOM_AXIS_BODY @ d_body
        ahead = np.maximum(proj_b, 0.0)
        k = np.flatnonzero(d2 - ahead * ahead <= r * r)  # the ray meets the sphere's line section
        if len(k):
            t = ray_sphere_distance_local(proj_b[k], d2[k], r)
            cand.append((_BOTTOM * n + i[k], t, 4 * j[k] + HIT_FINKEN))
        extra = np.flatnonzero(bottom_len > self.side_range)
        if len(extra):
            ei, ej = self._long_ray_pairs(p, world[_BOTTOM], bottom_len, extra, tree)
            de = np.take(p_t, ej, axis=1) - np.take(p_t, ei, axis=1)
            t = ray_sphere_distance_local((de * world[_BOTTOM][:, ei]).sum(axis=0), (de * de).sum(axis=0), r)
            cand.append((_BOTTOM * n + ei, t, 4 * ej + HIT_FINKEN))

    def _long_ray_pairs(self, p, ray, bottom_len, extra, tree):
        """(i, j) for finkens i in `extra` and any other j whose sphere may meet i's ray.

        May repeat pairs the side-range search already found; the reduction does not mind.
        """
        r = self.finken_radius
        half = 0.5 * bottom_len[extra]
        mid = p[extra] + half[:, None] * ray[:, extra].T
        if tree is None:
            dm = p[None, :, :] - mid[:, None, :]
            ei, ej = np.nonzero((dm * dm).sum(axis=-1) <= ((half + r) ** 2)[:, None])
        else:
            hits = tree.query_ball_point(mid, half + r, return_sorted=False)
            counts = np.fromiter(map(len, hits), dtype=np.intp, count=len(hits))
            ei = np.repeat(np.arange(len(extra)), counts)
            ej = np.fromiter(chain.from_iterable(hits), dtype=np.intp, count=int(counts.sum()))
        ei = extra[ei]
        keep = ej != ei  # never itself
        return ei[keep], ej[keep]

    @staticmethod
    def _reduce(best, code, cand, ranges) -> None:
        """Per-cell minimum over the candidates; a candidate replaces the floor if nearer.

        ``np.minimum.at`` gives the per-cell minima without sorting (a lexsort of the
        candidates costs several times more); the winner is the first candidate that
        attains the minimum, so equal distances resolve the same way every time.
        """
        cell = np.concatenate([c[0] for c in cand])
        dist = np.concatenate([c[1] for c in cand])
        codes = np.concatenate([c[2] for c in cand])
        nearest = np.full(best.shape, np.inf)
        np.minimum.at(nearest.reshape(-1), cell, dist)
        nearest[nearest > ranges[:, None]] = np.inf
        nearest = nearest.reshape(-1)
        flat = best.reshape(-1)
        wins = nearest < flat  # strict: the floor keeps ties
        cells = np.flatnonzero(wins)
        if not len(cells):
            return
        nearest[~wins] = np.nan  # no candidate equals NaN
        w = np.flatnonzero(dist == nearest[cell])
        first = np.full(flat.shape, len(cell))
        np.minimum.at(first, cell[w], w)
        k = first[cells]
        flat[cells] = dist[k]
        code.reshape(-1)[cells] = codes[k]


def _split(k: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """(k // m, k % m); the scalar floor division is far faster than np.divmod."""
    q = k // m
    return q, k - q * m


@lru_cache(maxsize=_ALL_PAIRS_BELOW)
def _triu(n: int) -> tuple[np.ndarray, np.ndarray]:
    """All unordered pairs of n rows (cached: small swarms ask for the same n every step)."""
    a, b = np.triu_indices(n, 1)
    a.flags.writeable = False
    b.flags.writeable = False
    return a, b
