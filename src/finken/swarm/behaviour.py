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

from dataclasses import dataclass

import numpy as np

from ..frames import SENSOR_NAMES
from .config import SwarmConfig, prepare_config
from .functions import CONE_HALF_ANGLE, desired_distance

FRONT, BACK, LEFT, RIGHT = range(4)
#: Each side sensor's two neighbours, as the spec's wall check uses them.
_NEIGHBOUR_A = np.array([LEFT, LEFT, FRONT, FRONT])
_NEIGHBOUR_B = np.array([RIGHT, RIGHT, BACK, BACK])
#: A side reading d is an object at d·(axis): front −x, back +x, left −y, right +y.
_OBJECT_SIGN = np.array([-1.0, 1.0, -1.0, 1.0])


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
        rows = np.searchsorted(self.ids, ids)
        rows = np.minimum(rows, max(len(self.ids) - 1, 0))
        known = (self.ids[rows] == ids) if len(self.ids) else np.zeros(len(ids), dtype=bool)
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


def get_errors(
    orientation: np.ndarray,
    distances: np.ndarray,
    memory: SwarmArrays,
    config: SwarmConfig,
    rng: np.random.Generator,
) -> SwarmErrors:
    """:func:`finken.swarm.functions.get_errors` for all finkens; updates ``memory`` in place.

    ``orientation`` is (n, 3) pitch, roll, yaw in degrees; ``distances`` (n, 5) in the
    order front, back, left, right, bottom, NaN for nothing detected.
    """
    with np.errstate(divide="ignore", invalid="ignore"):  # NaN readings flow through as "no reading"
        return _get_errors(orientation, distances, memory, config, rng)


def _get_errors(orientation, distances, memory, config, rng) -> SwarmErrors:
    side, bottom = distances[:, :4], distances[:, 4]
    valid = ~np.isnan(bottom)
    has = ~np.isnan(side)
    pitch, roll = orientation[:, 0], orientation[:, 1]

    # 1. floor
    angle = np.stack([-pitch, pitch, -roll, roll], axis=-1)
    cosine = np.cos(np.radians(CONE_HALF_ANGLE - angle))
    floor = has & (cosine > 0.0) & (np.abs(side - bottom[:, None] / cosine) < config.floor_detection.difference_range)

    # 2. walls
    a, b = side[:, _NEIGHBOUR_A], side[:, _NEIGHBOUR_B]
    all_three = has & ~np.isnan(a) & ~np.isnan(b)
    hypotenuse = np.sqrt(a * a + b * b)
    altitude = np.where(hypotenuse > 0.0, a * b / hypotenuse, 0.0)
    wall = all_three & (np.abs(side - altitude) < config.wall_detection.difference_range)
    counted = np.where(wall, memory.wall_counters + 1, memory.wall_counters)
    yaw_required = wall & (counted > config.wall_detection.yaw_change_required_interval)
    counters = np.where(~wall | yaw_required, 0, counted)

    # 3. yaw (rare: computed only for the finkens that must turn)
    front_back = yaw_required[:, FRONT] | yaw_required[:, BACK]
    left_right = yaw_required[:, LEFT] | yaw_required[:, RIGHT]
    yaw = np.full(len(side), np.nan)
    turn = np.flatnonzero(front_back | left_right)
    if len(turn):
        fb = front_back[turn]
        s = side[turn]
        yaw[turn] = np.where(
            fb, np.degrees(np.arctan2(s[:, LEFT], s[:, RIGHT])), np.degrees(np.arctan2(s[:, FRONT], s[:, BACK]))
        )

    # 4. objects
    wall_fb = wall[:, FRONT] | wall[:, BACK]
    wall_lr = wall[:, LEFT] | wall[:, RIGHT]
    wall_beside = np.stack([wall_lr, wall_lr, wall_fb, wall_fb], axis=-1)
    kept = has & ~floor & ~wall_beside
    kept_distances = np.where(kept, side, np.nan)

    # 5. height and stability
    z = config.height.value - bottom
    turning = yaw_required.any(axis=1)
    stable = valid & (np.abs(z) < config.height.stability_range) & ~turning

    # 6. random position
    random_position = np.where(stable[:, None], memory.random_position, 0.0)
    due = np.flatnonzero(stable & (memory.step % config.random_position.update_interval == 0))
    if len(due):
        u = rng.random((len(due), 4))
        free = ~kept[due]
        low = u < 0.5
        x = (
            np.where(free[:, FRONT], np.where(low[:, FRONT], -1.0, 0.0), 0.0)
            + np.where(free[:, BACK], np.where(low[:, BACK], 0.0, 1.0), 0.0)
        )
        y = (
            np.where(free[:, LEFT], np.where(low[:, LEFT], -1.0, 0.0), 0.0)
            + np.where(free[:, RIGHT], np.where(low[:, RIGHT], 0.0, 1.0), 0.0)
        )
        rp = config.random_position
        factor = np.where(has[due].any(axis=1), rp.object_detected_factor, rp.no_object_detected_factor)
        random_position[due] = np.stack([x * factor, y * factor], axis=-1)

    # attraction–repulsion, summed front, back, left, right as the reference does
    ar = config.attraction_repulsion
    d = np.where(kept, side, 0.0)
    factor = ar.a - ar.b * np.exp(-(d * d) / ar.c)
    term = np.where(kept, _OBJECT_SIGN * d * factor, 0.0)
    sx = (0.0 + term[:, FRONT]) + term[:, BACK]
    sy = (0.0 + term[:, LEFT]) + term[:, RIGHT]
    pull = ar.w_target * ar.a
    x_error = ar.w_cohesion * sx + random_position[:, 0] * pull
    y_error = ar.w_cohesion * sy + random_position[:, 1] * pull

    # 7. write back the memory of the finkens that had a bottom reading
    memory.wall_counters[valid] = counters[valid]
    memory.random_position[valid] = random_position[valid]
    memory.detected[valid, :4] = kept_distances[valid]
    memory.detected[valid, 4] = bottom[valid]
    memory.step[valid] += 1
    nan = np.full(len(bottom), np.nan)
    return SwarmErrors(
        x=np.where(valid, x_error, nan),
        y=np.where(valid, y_error, nan),
        z=np.where(valid, z, nan),
        yaw=np.where(valid, yaw, nan),
        yaw_change_required=valid & turning,
    )


def adjust_parameters(
    errors: np.ndarray, memory: SwarmArrays, config: SwarmConfig, dt: float
) -> np.ndarray:
    """Pitch, roll, throttle (n, 3) from x, y, z errors (n, 3): the spec's PIDs and limits.

    Column k uses ``cfg.pid.{x,y,z}`` and ``cfg.{pitch,roll,throttle}``. A NaN error
    resets that controller and gives the default.
    """
    gains = [config.pid.x, config.pid.y, config.pid.z]
    limits = [config.pitch, config.roll, config.throttle]
    p = np.array([g.p for g in gains])
    i = np.array([g.i for g in gains])
    d = np.array([g.d for g in gains])
    missing = np.isnan(errors)
    e = np.where(missing, 0.0, errors)
    integral = memory.integral + e * dt
    derivative = np.where(memory.previous_error == 0, 0.0, (e - memory.previous_error) / dt)
    output = p * e + i * integral + d * derivative
    memory.integral = np.where(missing, 0.0, integral)
    memory.previous_error = np.where(missing, 0.0, e)
    output = np.where(missing, 0.0, output)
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
        commands = adjust_parameters(np.stack([errors.x, errors.y, errors.z], axis=-1), self.memory,
                                     self.config, sim.control_dt)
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


__all__ = ["SENSOR_NAMES", "SwarmArrays", "SwarmBehaviour", "SwarmErrors", "adjust_parameters", "adjust_yaw", "get_errors"]
