"""Running the sensor models (:mod:`finken.sensors.models`) on the exact readings of all finkens.

:class:`SonarPipeline` keeps the exact readings of the last few control steps (as
many as the longest ``update_period + latency`` needs) and turns them into the
modelled readings of one step in one compiled pass over all finkens and sensors.

Randomness is *counter-based*: every random number is a hash (SplitMix64's mixer)
of the simulation's noise key, the finken's id, the ping's number and the sensor —
not a draw from ``sim.rng``. So the behaviour's draws from ``sim.rng`` (and with
them every trajectory of an ideal scene) stay exactly as they were; a reading
does not depend on how often or in which order anything is sensed; a held reading
is the same number until the next ping; adding or removing a finken changes no
other finken's noise; and a replay of a recording reproduces the readings bit for
bit. The noise key is derived from the seed (:func:`noise_key`). Gaussian numbers
come from the hashed uniforms by the inverse normal CDF (Acklam's rational
approximation, relative error below 1.2e-9).
"""

from __future__ import annotations

import math

import numpy as np

from .geometry import kernel, small_kernel
from .models import ColourModel, SensorModels

__all__ = ["SonarPipeline", "colour_reading", "noise_key", "normal_of", "uniform_of"]

_HIT_NONE = 0
_N_SENSORS = 5
_SIDES = 4
#: Hash streams: a finken's ping phase, a reading's noise, a ping's dropout, a colour pixel.
_PHASE, _NOISE, _DROP, _COLOUR = 0, 1, 2, 3
#: Ping numbers are offset so that early (negative) ones hash like any other.
_PING_OFFSET = 1 << 40
#: Small slack so that a ping exactly at a control step's time counts as arrived.
_EPS = 1e-9

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_TWO_53 = 1.0 / 9007199254740992.0


def noise_key(seed: int) -> int:
    """The sensor noise's 64-bit key for a simulation seed (independent of ``sim.rng``'s stream)."""
    return int(np.random.SeedSequence([int(seed), 0x50AA2]).generate_state(1, np.uint64)[0])


# ------------------------------------------------------------------ random numbers


@small_kernel
def _mix(x):  # pragma: no cover - compiled
    z = x + _GOLDEN
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@small_kernel
def _hash(key, a, b, c):  # pragma: no cover - compiled
    """A 64-bit hash of (key, a, b, c), all uint64."""
    return _mix(_mix(_mix(key ^ a) ^ b) ^ c)


@small_kernel
def _uniform(key, a, b, c):  # pragma: no cover - compiled
    """Uniform in (0, 1) from the hash (53 bits, never 0 or 1)."""
    return (np.float64(_hash(key, a, b, c) >> _S11) + 0.5) * _TWO_53


# Acklam's coefficients are written into the expressions: numba folds literals, not tuple globals.


@small_kernel
def _tail(p):  # pragma: no cover - compiled
    """Φ⁻¹(p) for p < 0.02425 (the lower tail)."""
    q = math.sqrt(-2.0 * math.log(p))
    numerator = (
        (((-7.784894002430293e-03 * q - 3.223964580411365e-01) * q - 2.400758277161838e00) * q - 2.549732539343734e00)
        * q
        + 4.374664141464968e00
    ) * q + 2.938163982698783e00
    denominator = (
        ((7.784695709041462e-03 * q + 3.224671290700398e-01) * q + 2.445134137142996e00) * q + 3.754408661907416e00
    ) * q + 1.0
    return numerator / denominator


@small_kernel
def _inverse_normal(p):  # pragma: no cover - compiled
    """Φ⁻¹(p) for p in (0, 1): Acklam's rational approximation."""
    if p < 0.02425:
        return _tail(p)
    if p > 0.97575:
        return -_tail(1.0 - p)
    q = p - 0.5
    r = q * q
    numerator = (
        (((-3.969683028665376e01 * r + 2.209460984245205e02) * r - 2.759285104469687e02) * r + 1.383577518672690e02) * r
        - 3.066479806614716e01
    ) * r + 2.506628277459239e00
    denominator = (
        (((-5.447609879822406e01 * r + 1.615858368580409e02) * r - 1.556989798598866e02) * r + 6.680131188771972e01) * r
        - 1.328068155288572e01
    ) * r + 1.0
    return numerator * q / denominator


@kernel
def _uniforms(key, a, b, c, out):  # pragma: no cover - compiled
    for k in range(out.shape[0]):
        out[k] = _uniform(np.uint64(key), np.uint64(a[k]), np.uint64(b[k]), np.uint64(c[k]))


@kernel
def _normals(key, a, b, c, out):  # pragma: no cover - compiled
    for k in range(out.shape[0]):
        out[k] = _inverse_normal(_uniform(np.uint64(key), np.uint64(a[k]), np.uint64(b[k]), np.uint64(c[k])))


def _keys(a, b, c) -> tuple[np.ndarray, ...]:
    a, b, c = np.broadcast_arrays(*(np.asarray(v, dtype=np.int64) for v in (a, b, c)))
    return tuple(np.ascontiguousarray(v.ravel()) for v in (a, b, c))


def uniform_of(key: int, a, b, c) -> np.ndarray:
    """The counter-based uniforms of (a, b, c) (arrays of non-negative ints, broadcast)."""
    a_, b_, c_ = _keys(a, b, c)
    out = np.empty(len(a_))
    _uniforms(np.uint64(key), a_, b_, c_, out)
    return out.reshape(np.broadcast(np.asarray(a), np.asarray(b), np.asarray(c)).shape)


def normal_of(key: int, a, b, c) -> np.ndarray:
    """The counter-based standard normals of (a, b, c)."""
    a_, b_, c_ = _keys(a, b, c)
    out = np.empty(len(a_))
    _normals(np.uint64(key), a_, b_, c_, out)
    return out.reshape(np.broadcast(np.asarray(a), np.asarray(b), np.asarray(c)).shape)


# ------------------------------------------------------------------ sonars


def _parameters(models: SensorModels) -> np.ndarray:
    rows = []
    for sonar in (models.side, models.bottom):
        rows.append(
            [
                sonar.update_period,
                sonar.latency,
                sonar.min_range,
                sonar.max_range,
                sonar.resolution,
                sonar.noise_sigma,
                sonar.noise_per_metre,
                sonar.bias,
                sonar.dropout,
                1.0 if sonar.no_echo == "max_range" else 0.0,
            ]
        )
    return np.array(rows, dtype=np.float64)


class SonarPipeline:
    """The sonar models of one simulation: exact readings in, modelled readings out (see the module docs)."""

    def __init__(self, models: SensorModels, control_dt: float, key: int) -> None:
        self.models = models
        self.control_dt = float(control_dt)
        self.key = np.uint64(key)
        self._parameters = _parameters(models)
        longest = max(s.update_period + s.latency for s in (models.side, models.bottom))
        self.depth = int(math.ceil(longest / self.control_dt - _EPS)) + 2
        self._steps = np.full(self.depth, -1, dtype=np.int64)
        self._counts = np.zeros(self.depth, dtype=np.int64)
        self._sigma = self._uniform = np.empty((0, _N_SENSORS))
        self._held = (
            np.zeros(1, dtype=np.int64),  # how many rows the last call reported
            np.zeros(0, dtype=np.int64),  # their ids
            np.zeros((0, 2), dtype=np.int64),  # their side and bottom ping numbers
            np.zeros((0, _N_SENSORS)),
            np.zeros((0, _N_SENSORS), dtype=np.int8),
            np.zeros((0, _N_SENSORS), dtype=np.int64),
        )
        self._allocate(0)

    def _allocate(self, capacity: int) -> None:
        old = getattr(self, "_ids", None)
        self._ids = np.zeros((self.depth, capacity), dtype=np.int64)
        self._distance = np.zeros((self.depth, capacity, _N_SENSORS))
        self._kind = np.zeros((self.depth, capacity, _N_SENSORS), dtype=np.int8)
        self._hit = np.zeros((self.depth, capacity, _N_SENSORS), dtype=np.int64)
        if old is not None and old.shape[1]:
            keep = old.shape[1]
            self._ids[:, :keep] = old
            self._distance[:, :keep] = self._old[0]
            self._kind[:, :keep] = self._old[1]
            self._hit[:, :keep] = self._old[2]

    def _grow(self, n: int) -> None:
        if n > self._ids.shape[1]:
            self._old = (self._distance, self._kind, self._hit)
            self._allocate(max(n, 2 * self._ids.shape[1], 16))
            del self._old

    def __call__(
        self, step: int, ids: np.ndarray, distance: np.ndarray, kind: np.ndarray, hit_id: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Remember the exact readings of ``step`` (rows = ``ids``, increasing) and return the modelled ones."""
        n = len(ids)
        self._grow(n)
        e = step % self.depth
        self._steps[e] = step
        self._counts[e] = n
        self._ids[e, :n] = ids
        self._distance[e, :n] = distance
        self._kind[e, :n] = kind
        self._hit[e, :n] = hit_id
        out_d = np.empty((n, _N_SENSORS))
        out_k = np.empty((n, _N_SENSORS), dtype=np.int8)
        out_h = np.empty((n, _N_SENSORS), dtype=np.int64)
        if len(self._sigma) < n:  # scratch space of the kernel and the last call's readings
            grown = max(n, 2 * len(self._sigma))
            self._sigma, self._uniform = np.empty((grown, _N_SENSORS)), np.empty((grown, _N_SENSORS))
            held = self._held
            self._held = (
                held[0],
                np.resize(held[1], grown),
                np.resize(held[2], (grown, 2)),
                np.resize(held[3], (grown, _N_SENSORS)),
                np.resize(held[4], (grown, _N_SENSORS)),
                np.resize(held[5], (grown, _N_SENSORS)),
            )
        _model(
            int(step),
            self.control_dt,
            self.key,
            np.ascontiguousarray(ids, dtype=np.int64),
            self._steps,
            self._counts,
            self._ids,
            self._distance,
            self._kind,
            self._hit,
            self._parameters,
            out_d,
            out_k,
            out_h,
            self._sigma,
            self._uniform,
            *self._held,
        )
        return out_d, out_k, out_h

    def ping_phases(self, ids: np.ndarray) -> np.ndarray:
        """Each finken's ping phase as a fraction of the update period (n,), in [0, 1)."""
        ids = np.asarray(ids, dtype=np.int64)
        return uniform_of(int(self.key), ids, 0, _PHASE)


@small_kernel
def _find(ids, count, fid):  # pragma: no cover - compiled
    """The row of ``fid`` in the sorted ``ids[:count]``, −1 if absent."""
    a, b = 0, count
    while a < b:
        m = (a + b) // 2
        if ids[m] < fid:
            a = m + 1
        else:
            b = m
    return a if a < count and ids[a] == fid else -1


@kernel
def _model(
    step, dt, key, ids, ring_steps, ring_counts, ring_ids, ring_distance, ring_kind, ring_hit, parameters, out_d, out_k,
    out_h, sigma, uniform, held_n, held_ids, held_ping, held_d, held_k, held_h,
):  # pragma: no cover - compiled  # fmt: skip
    """Two passes: the pings' exact readings and uniforms, then noise, rounding and clamps.

    (Hashing and the inverse normal CDF in one loop ran four times slower than in two.)
    A reading whose ping is the one the last call reported for the same finken is
    copied from that call (``held_*``): it is the same number, computed from the same
    exact reading of an earlier step, and copying it halves the work at 10 Hz.
    """
    depth = ring_steps.shape[0]
    n = ids.shape[0]
    t = step * dt
    per_step = 1.0 / dt
    rates = (
        1.0 / parameters[0, 0] if parameters[0, 0] > 0.0 else 0.0,
        1.0 / parameters[1, 0] if parameters[1, 0] > 0.0 else 0.0,
    )
    for i in range(n):
        fid = np.uint64(ids[i])
        phase01 = _uniform(key, fid, np.uint64(0), np.uint64(_PHASE))
        for group in range(2):
            period, latency = parameters[group, 0], parameters[group, 1]
            sigma0, sigma1 = parameters[group, 5], parameters[group, 6]
            bias, dropout = parameters[group, 7], parameters[group, 8]
            no_echo = parameters[group, 3] if parameters[group, 9] > 0.0 else math.nan
            if period > 0.0:  # (multiplications by the inverses: divisions cost most of this loop)
                phase = phase01 * period
                ping = math.floor((t - latency - phase) * rates[group] + _EPS)
                sampled = math.floor((phase + ping * period) * per_step + _EPS)
            else:
                sampled = math.floor((t - latency) * per_step + _EPS)
                ping = sampled
            j = np.int64(sampled)
            first, last = (0, _SIDES) if group == 0 else (_SIDES, _SIDES + 1)
            if i < held_n[0] and held_ids[i] == ids[i] and held_ping[i, group] == ping and j < step:
                for s in range(first, last):
                    out_d[i, s], out_k[i, s], out_h[i, s] = held_d[i, s], held_k[i, s], held_h[i, s]
                    sigma[i, s] = -1.0  # final already
                continue
            held_ping[i, group] = ping
            lag = step - j
            row = -1
            e = 0
            if j >= 0 and 0 <= lag < depth:
                e = j % depth
                if ring_steps[e] == j:
                    if i < ring_counts[e] and ring_ids[e, i] == ids[i]:
                        row = i  # the usual case: the same finkens as then
                    else:
                        row = _find(ring_ids[e], ring_counts[e], ids[i])
            ping_key = np.uint64(np.int64(ping) + _PING_OFFSET)
            for s in range(first, last):
                sigma[i, s] = 0.0
                if row < 0:  # no ping has reported yet (just added)
                    out_d[i, s], out_k[i, s], out_h[i, s] = math.nan, _HIT_NONE, -1
                    continue
                d = ring_distance[e, row, s]
                kind = ring_kind[e, row, s]
                lost = False
                if dropout > 0.0:
                    stream = np.uint64(_DROP * 8 + s)
                    lost = _uniform(key ^ stream, fid, ping_key, stream) < dropout
                if kind == _HIT_NONE or lost:
                    out_d[i, s], out_k[i, s], out_h[i, s] = no_echo, _HIT_NONE, -1
                    continue
                out_d[i, s], out_k[i, s], out_h[i, s] = d + bias, kind, ring_hit[e, row, s]
                sigma[i, s] = sigma0 + sigma1 * d
                if sigma[i, s] > 0.0:
                    stream = np.uint64(_NOISE * 8 + s)
                    uniform[i, s] = _uniform(key ^ stream, fid, ping_key, stream)
    for group in range(2):
        low, high, resolution = parameters[group, 2], parameters[group, 3], parameters[group, 4]
        steps = 1.0 / resolution if resolution > 0.0 else 0.0
        first, last = (0, _SIDES) if group == 0 else (_SIDES, _SIDES + 1)
        for i in range(n):
            for s in range(first, last):
                if out_k[i, s] == _HIT_NONE or sigma[i, s] < 0.0:
                    continue
                value = out_d[i, s]
                if sigma[i, s] > 0.0:
                    value += sigma[i, s] * _inverse_normal(uniform[i, s])
                if resolution > 0.0:
                    value = math.floor(value * steps + 0.5) * resolution
                out_d[i, s] = min(max(value, low), high)
    for i in range(n):
        held_ids[i] = ids[i]
        for s in range(_N_SENSORS):
            held_d[i, s], held_k[i, s], held_h[i, s] = out_d[i, s], out_k[i, s], out_h[i, s]
    held_n[0] = n


# ------------------------------------------------------------------ colour


def colour_reading(model: ColourModel, lightness: np.ndarray, ids: np.ndarray, step: int, key: int) -> np.ndarray:
    """Modelled lightness for (n, …) exact values: noise (keyed by id, step, pixel), clip, quantization."""
    values = np.asarray(lightness, dtype=np.float64)
    if model.passthrough or values.size == 0:
        return values
    n = values.shape[0]
    pixels = int(values.size // n)
    out = values.reshape(n, pixels).copy()
    if model.noise_sigma > 0.0:
        ids = np.asarray(ids, dtype=np.int64).reshape(n, 1)
        pixel = np.arange(pixels, dtype=np.int64).reshape(1, pixels)
        noise = normal_of(key ^ _COLOUR, ids, int(step) + _PING_OFFSET, _COLOUR * 64 + pixel)
        out += model.noise_sigma * noise
    np.clip(out, 0.0, 1.0, out=out)
    if model.bits > 0:
        levels = float((1 << model.bits) - 1)
        out = np.floor(out * levels + 0.5) / levels
    return out.reshape(values.shape)
