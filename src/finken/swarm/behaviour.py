"""The spec's swarm behaviour for all finkens at once, on arrays.

:class:`SwarmBehaviour` is a :class:`~finken.simulation.Simulation` controller: once
per control step it reads every finken's sensors and attitude and sets every
finken's pitch, roll, throttle and yaw. It is :func:`~finken.swarm.functions.get_errors`,
:func:`~finken.swarm.functions.adjust_parameter` and
:func:`~finken.swarm.functions.adjust_yaw` applied row-wise — same operations in the
same order, so the numbers are bit-identical to running one
:class:`~finken.swarm.finken.Finken` controller per finken (tested). "No reading"
(the spec's nil) is NaN here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from ..frames import SENSOR_NAMES
from ..pid import pid_update
from ..simulation import rows_by_id
from .config import SwarmConfig, prepare_config
from .functions import DEGREE, RADIAN, desired_distance
from .tilt import is_distance_to_floor_tilted, side_down_cosines, tilt_compensated_height

FRONT, BACK, LEFT, RIGHT = range(4)
#: Each side sensor's two neighbours, as the spec's wall check uses them.
_NEIGHBOUR_A = np.array([LEFT, LEFT, FRONT, FRONT])
_NEIGHBOUR_B = np.array([RIGHT, RIGHT, BACK, BACK])
#: A side reading d is an object at d·(axis): front (−d, 0, 0), back (d, 0, 0), left (0, −d, 0), right (0, d, 0).
_OBJECT_X = np.array([-1.0, 1.0, 0.0, 0.0])
_OBJECT_Y = np.array([0.0, 0.0, -1.0, 1.0])
#: The random step per side for u < 0.5 and u ≥ 0.5, on axis x (0) or y (1).
_RANDOM_AXIS = np.array([0, 0, 1, 1])
_RANDOM_LOW = np.array([-1.0, 0.0, -1.0, 0.0])
_RANDOM_HIGH = np.array([0.0, 1.0, 0.0, 1.0])


@dataclass
class SwarmArrays:
    """Per-finken memory of the behaviour, one row per finken (``ids``)."""

    ids: np.ndarray
    step: np.ndarray  # (n,) int: get_errors calls with a bottom reading
    wall_counters: np.ndarray  # (n, 4) int: front, back, left, right
    detected: np.ndarray  # (n, 5) kept distances (NaN where dropped), bottom last
    random_position: np.ndarray  # (n, 2) relative x, y
    integral: np.ndarray  # (n, 3) PID x, y, z
    previous_error: np.ndarray  # (n, 3)

    @classmethod
    def empty(cls, ids: np.ndarray) -> SwarmArrays:
        n = len(ids)
        return cls(
            ids=ids.copy(),
            step=np.zeros(n, dtype=np.int64),
            wall_counters=np.zeros((n, 4), dtype=np.int64),
            detected=np.full((n, 5), np.nan),
            random_position=np.zeros((n, 2)),
            integral=np.zeros((n, 3)),
            previous_error=np.zeros((n, 3)),
        )

    def follow(self, ids: np.ndarray) -> SwarmArrays:
        """The same memory for a new set of finkens: kept rows copied, new rows fresh."""
        if np.array_equal(ids, self.ids):
            return self
        fresh = SwarmArrays.empty(ids)
        rows, known = rows_by_id(self.ids, ids)
        for name in ("step", "wall_counters", "detected", "random_position", "integral", "previous_error"):
            getattr(fresh, name)[known] = getattr(self, name)[rows[known]]
        return fresh


@dataclass(frozen=True)
class SwarmErrors:
    """Errors of all finkens, NaN where the spec has nil."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    yaw: np.ndarray
    yaw_change_required: np.ndarray  # (n,) bool: the finken is turning away from a wall


@dataclass(frozen=True)
class Detection:
    """What steps 1–5 of the spec's getErrors find for every finken (one row each)."""

    kept: np.ndarray  # (n, 4) bool: the side reading is an object (not floor, not beside a wall)
    yaw: np.ndarray  # (n,) the yaw error, NaN where no turn is required
    stable: np.ndarray  # (n,) bool: at height and not turning
    turning: np.ndarray  # (n,) bool: a side sees a wall long enough to require a turn
    due: np.ndarray  # (n,) bool: stable and due a new random position
    any_reading: np.ndarray  # (n,) bool: some side reading at all
    valid: np.ndarray  # (n,) bool: a bottom reading (else nothing is computed)
    floor: np.ndarray  # (n, 4) bool: the floor rule says this side reading is the floor
    wall: np.ndarray  # (n, 4) bool: the wall rule says this side faces a wall
    height: np.ndarray  # (n,) the height the behaviour flies by: the bottom reading, or tilt-compensated


def usable(distances: np.ndarray, config: SwarmConfig) -> np.ndarray:
    """The readings the behaviour uses: side readings beyond ``readings.max_distance`` become NaN."""
    limit = config.readings.max_distance
    if limit is None:
        return distances
    out = np.array(distances, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        out[:, :4][out[:, :4] > limit] = np.nan
    return out


def detect(orientation: np.ndarray, distances: np.ndarray, memory: SwarmArrays, config: SwarmConfig) -> Detection:
    """Steps 1–5 of :func:`finken.swarm.functions.get_errors` for all finkens, in one compiled pass.

    Floors, walls, the yaw error, the kept objects and who is stable and due a random
    position, from the readings and attitude alone. Updates ``memory`` in place as
    get_errors does for these steps: the wall counters, the kept distances
    (``detected``) and the step count, for the finkens with a bottom reading. Used by
    the behaviour and, to watch any controller, by the swarm scenario's metrics.
    """
    fd, wd, rp = config.floor_detection, config.wall_detection, config.random_position
    orientation = np.ascontiguousarray(orientation, dtype=np.float64)
    distances = np.ascontiguousarray(usable(distances, config), dtype=np.float64)
    kept, counters, yaw, stable, turning, due, any_reading, floor, wall, height = _detect(
        orientation,
        distances,
        memory.wall_counters,
        memory.step,
        fd.difference_range,
        fd.tilt_compensation,
        fd.cone_half_angle,
        wd.difference_range,
        wd.yaw_change_required_interval,
        config.height.value,
        config.height.stability_range,
        rp.update_interval,
    )
    valid = ~np.isnan(distances[:, 4])
    memory.wall_counters[valid] = counters[valid]
    memory.detected[valid, :4] = np.where(kept, distances[:, :4], np.nan)[valid]
    memory.detected[valid, 4] = distances[valid, 4]
    memory.step[valid] += 1
    return Detection(kept, yaw, stable, turning, due, any_reading, valid, floor, wall, height)


def get_errors(
    orientation: np.ndarray,
    distances: np.ndarray,
    memory: SwarmArrays,
    config: SwarmConfig,
    rng: np.random.Generator,
) -> SwarmErrors:
    """:func:`finken.swarm.functions.get_errors` for all finkens; updates ``memory`` in place.

    ``orientation`` is (n, 3) pitch, roll, yaw in degrees; ``distances`` (n, 5) in the
    order front, back, left, right, bottom, NaN for nothing detected. Two compiled
    passes over the finkens, with the random draws between them: the first
    (:func:`detect`) finds floors, walls, the kept objects and who is due a new random
    position; those draw ``rng.random((k, 4))`` in row order (what k calls of
    ``rng.random(4)`` give); the second forms the errors.
    """
    distances = np.ascontiguousarray(usable(distances, config), dtype=np.float64)
    found = detect(orientation, distances, memory, config)
    draws = np.zeros((len(distances), 4))
    rows = np.flatnonzero(found.due)
    if len(rows):
        draws[rows] = rng.random((len(rows), 4))
    rp, ar = config.random_position, config.attraction_repulsion
    random_position = memory.random_position.copy()
    x, y = _attract(
        distances,
        found.kept,
        found.stable,
        found.due,
        found.any_reading,
        draws,
        random_position,
        rp.object_detected_factor,
        rp.no_object_detected_factor,
        ar.a,
        ar.b,
        ar.c,
        ar.w_cohesion,
        ar.w_target,
    )
    memory.random_position[found.valid] = random_position[found.valid]
    z = config.height.value - found.height
    return SwarmErrors(x=x, y=y, z=z, yaw=found.yaw, yaw_change_required=found.turning)


@numba.njit(cache=True)
def _detect(
    orientation,
    distances,
    wall_counters,
    step,
    floor_range,
    tilt,
    half_angle,
    wall_range,
    yaw_interval,
    height,
    stability_range,
    update_interval,
):  # pragma: no cover - compiled
    """Steps 1–5 of the spec's getErrors for every finken (see functions.get_errors)."""
    n = distances.shape[0]
    floors = np.zeros((n, 4), dtype=np.bool_)
    walls = np.zeros((n, 4), dtype=np.bool_)
    heights = np.full(n, np.nan)
    kept = np.zeros((n, 4), dtype=np.bool_)
    counters = wall_counters.copy()
    yaw = np.full(n, np.nan)
    stable = np.zeros(n, dtype=np.bool_)
    turning = np.zeros(n, dtype=np.bool_)
    due = np.zeros(n, dtype=np.bool_)
    any_reading = np.zeros(n, dtype=np.bool_)
    floor = np.zeros(4, dtype=np.bool_)
    wall = np.zeros(4, dtype=np.bool_)
    required = np.zeros(4, dtype=np.bool_)
    for k in range(n):
        bottom = distances[k, 4]
        if np.isnan(bottom):
            continue
        d = distances[k, :4]
        pitch, roll = orientation[k, 0], orientation[k, 1]
        if tilt:
            level = tilt_compensated_height(bottom, pitch, roll)
            downs = side_down_cosines(pitch, roll)
            for s in range(4):
                floor[s] = (not np.isnan(d[s])) and is_distance_to_floor_tilted(
                    d[s], level, downs[s], half_angle, floor_range
                )
                any_reading[k] = any_reading[k] or not np.isnan(d[s])
        else:
            level = bottom
            angles = (-pitch, pitch, -roll, roll)
            for s in range(4):
                cosine = math.cos((half_angle - angles[s]) * DEGREE)
                floor[s] = (not np.isnan(d[s])) and cosine > 0.0 and abs(d[s] - bottom / cosine) < floor_range
                any_reading[k] = any_reading[k] or not np.isnan(d[s])
        heights[k] = level
        for s in range(4):
            a, b = d[_NEIGHBOUR_A[s]], d[_NEIGHBOUR_B[s]]
            wall[s] = required[s] = False
            if not (np.isnan(d[s]) or np.isnan(a) or np.isnan(b)):
                hypotenuse = math.sqrt(a * a + b * b)
                altitude = a * b / hypotenuse if hypotenuse > 0.0 else 0.0
                if abs(d[s] - altitude) < wall_range:
                    wall[s] = True
                    counters[k, s] += 1
                    required[s] = counters[k, s] > yaw_interval
            if not wall[s] or required[s]:
                counters[k, s] = 0
        if required[FRONT] or required[BACK]:
            yaw[k] = math.atan2(d[LEFT], d[RIGHT]) * RADIAN
        elif required[LEFT] or required[RIGHT]:
            yaw[k] = math.atan2(d[FRONT], d[BACK]) * RADIAN
        wall_fb = wall[FRONT] or wall[BACK]
        wall_lr = wall[LEFT] or wall[RIGHT]
        for s in range(4):
            beside = wall_lr if s < 2 else wall_fb
            kept[k, s] = (not np.isnan(d[s])) and not (floor[s] or beside)
        turning[k] = required[0] or required[1] or required[2] or required[3]
        stable[k] = abs(height - level) < stability_range and not turning[k]
        due[k] = stable[k] and step[k] % update_interval == 0
        for s in range(4):
            floors[k, s], walls[k, s] = floor[s], wall[s]
    return kept, counters, yaw, stable, turning, due, any_reading, floors, walls, heights


@numba.njit(cache=True)
def _attract(
    distances,
    kept,
    stable,
    due,
    any_reading,
    draws,
    random_position,
    object_factor,
    free_factor,
    a,
    b,
    c,
    w_cohesion,
    w_target,
):  # pragma: no cover - compiled
    """Step 6 of getErrors: the random position and the attraction–repulsion errors x, y."""
    n = distances.shape[0]
    x_error = np.full(n, np.nan)
    y_error = np.full(n, np.nan)
    for k in range(n):
        if np.isnan(distances[k, 4]):
            continue
        if not stable[k]:
            random_position[k, 0] = random_position[k, 1] = 0.0
        elif due[k]:
            position = np.zeros(2)
            for s in range(4):
                if not kept[k, s]:
                    low = draws[k, s] < 0.5
                    position[_RANDOM_AXIS[s]] += _RANDOM_LOW[s] if low else _RANDOM_HIGH[s]
            factor = object_factor if any_reading[k] else free_factor
            random_position[k, 0] = position[0] * factor
            random_position[k, 1] = position[1] * factor
        sx = sy = 0.0
        for s in range(4):
            if kept[k, s]:
                x = _OBJECT_X[s] * distances[k, s]
                y = _OBJECT_Y[s] * distances[k, s]
                z = 0.0 * distances[k, s]
                factor = a - b * math.exp(-(x * x + y * y + z * z) / c)
                sx, sy = sx + x * factor, sy + y * factor
        pull = w_target * a
        x_error[k] = w_cohesion * sx + random_position[k, 0] * pull
        y_error[k] = w_cohesion * sy + random_position[k, 1] * pull
    return x_error, y_error


def adjust_parameters(errors: np.ndarray, memory: SwarmArrays, config: SwarmConfig, dt: float) -> np.ndarray:
    """Pitch, roll, throttle (n, 3) from x, y, z errors (n, 3): the spec's PIDs and limits.

    Column k uses ``cfg.pid.{x,y,z}`` and ``cfg.{pitch,roll,throttle}``. A NaN error
    resets that controller and gives the default.
    """
    gains = [config.pid.x, config.pid.y, config.pid.z]
    limits = [config.pitch, config.roll, config.throttle]
    p = np.array([g.p for g in gains])
    i = np.array([g.i for g in gains])
    d = np.array([g.d for g in gains])
    output, memory.integral, memory.previous_error = pid_update(
        errors, memory.integral, memory.previous_error, p, i, d, dt
    )
    value = np.array([lim.default for lim in limits]) + output
    return np.clip(value, [lim.min for lim in limits], [lim.max for lim in limits])


def adjust_yaw(error: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Yaw commands: yaw + error, minus 90 above 90; NaN (leave alone) where error is NaN."""
    target = yaw + error
    return np.where(target > 90.0, target - 90.0, target)


class SwarmBehaviour:
    """The spec's behaviour as a :class:`~finken.simulation.Simulation` controller.

    ``config`` can be replaced while running (live tuning); PID states, counters and
    random positions carry over. ``sse`` and ``mse`` of the last step are kept.
    """

    def __init__(self, config: SwarmConfig | None = None) -> None:
        self.config = config if config is not None else prepare_config()
        self.memory = SwarmArrays.empty(np.zeros(0, dtype=np.int64))
        self.errors: SwarmErrors | None = None

    def __call__(self, sim) -> None:
        self.memory = self.memory.follow(sim.ids)
        orientation = sim.state.orientation
        errors = get_errors(orientation, sim.sense().distances, self.memory, self.config, sim.rng)
        self.errors = errors
        commands = adjust_parameters(
            np.stack([errors.x, errors.y, errors.z], axis=-1), self.memory, self.config, sim.control_dt
        )
        yaw = adjust_yaw(errors.yaw, orientation[:, 2])
        current = sim.commands
        yaw = np.where(np.isnan(yaw), current[:, 2], yaw)
        sim.set_commands(pitch=commands[:, 0], roll=commands[:, 1], throttle=commands[:, 2], yaw=yaw)

    @property
    def detected_distances(self) -> np.ndarray:
        """(n, 5): the last kept distances of every finken (the spec's detectedDistances)."""
        return self.memory.detected

    def sse(self) -> float:
        """The spec's SSE over every kept side distance of every finken."""
        return sse(self.memory.detected[:, :4], self.config)

    def mse(self) -> float:
        return mse(self.memory.detected[:, :4], self.config)


def sse(side_distances: np.ndarray, config: SwarmConfig) -> float:
    """Σ (desired − actual)² over the non-NaN entries of (n, 4) kept side distances."""
    values = side_distances[~np.isnan(side_distances)]
    return float(np.sum((desired_distance(config.attraction_repulsion) - values) ** 2))


def mse(side_distances: np.ndarray, config: SwarmConfig) -> float:
    count = int(np.sum(~np.isnan(side_distances)))
    return sse(side_distances, config) / count if count else float("nan")


__all__ = [
    "SENSOR_NAMES",
    "Detection",
    "SwarmArrays",
    "SwarmBehaviour",
    "SwarmErrors",
    "adjust_parameters",
    "adjust_yaw",
    "detect",
    "get_errors",
    "usable",
]
