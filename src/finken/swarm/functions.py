"""The spec's swarm behaviour (the original ``finken_util`` script) as small, pure Python functions.

One finken, one control step: :func:`get_errors` turns an orientation and five
distance readings into errors in x, y, z and yaw; :func:`adjust_parameter` turns an
error into a pitch, roll or throttle command through a :class:`PIDController`;
:func:`adjust_yaw` turns the yaw error into a yaw command. Everything lives in the
finken's relative frame of :mod:`finken.frames` (front −x, back +x, left −y,
right +y; angles in degrees), so a positive x error (target behind) asks for a
positive pitch and a positive y error (target to the right) for a positive roll.

These are the reference: the vectorized swarm behaviour must give the same numbers
as these functions applied finken by finken, bit for bit. Both use the C library's
``exp``, ``cos`` and ``atan2`` (Python's ``math`` here, the compiled kernels there),
the same degree/radian constants, and the same order of every sum, written down
where it matters. "No reading" is ``None`` (a ``NaN`` given
to :class:`FinkenReadings` becomes ``None``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..pid import PIDGains
from ..simulation import FinkenReadings
from .config import (
    AttractionRepulsionConfig,
    FloorDetectionConfig,
    LimitsConfig,
    SwarmConfig,
    WallDetectionConfig,
)
from .tilt import is_distance_to_floor_tilted, side_down_cosines, tilt_compensated_height

__all__ = [
    "SIDES",
    "Counter",
    "Errors",
    "Orientation",
    "PIDController",
    "SwarmContext",
    "adjust_parameter",
    "adjust_yaw",
    "are_distances_to_wall",
    "desired_distance",
    "get_attraction_repulsion_position",
    "get_errors",
    "get_yaw_error",
    "is_distance_to_floor",
    "mse",
    "sse",
]

#: The four side sensors, in the order used for every loop, sum and random draw.
SIDES = ("front", "back", "left", "right")

Vector3 = tuple[float, float, float]

#: The cone's lower edge lies this far below the sensor axis (half of the 90° opening).
CONE_HALF_ANGLE = 45.0
#: Degrees to radians and back, as one multiplication each (shared with the kernels).
DEGREE = math.pi / 180.0
RADIAN = 180.0 / math.pi


# --------------------------------------------------------------------------- small types


@dataclass
class Counter:
    """A mutable integer that a function can update in place (the spec's ``{value = 0}``)."""

    value: int = 0


@dataclass(frozen=True)
class Orientation:
    """Measured attitude in degrees (frames of :mod:`finken.frames`)."""

    pitch: float = 0.0
    roll: float = 0.0
    yaw: float = 0.0


@dataclass(frozen=True)
class Errors:
    """What the finken should compensate; ``None`` where there is nothing to do."""

    x: float | None = None
    y: float | None = None
    z: float | None = None
    yaw: float | None = None


@dataclass
class SwarmContext:
    """Everything one finken remembers between control steps (the spec's ``context``).

    ``step`` is the spec's ``counters.global``: the number of :func:`get_errors` calls
    that had a bottom reading so far. The four ``wall_detected_*`` counters count
    consecutive steps in which that sensor saw a wall. ``detected_distances`` holds the
    last step's kept distances (see :func:`get_errors`), ``random_position`` the
    current random target in the finken's relative frame.
    """

    step: int = 0
    wall_detected_front: Counter = field(default_factory=Counter)
    wall_detected_back: Counter = field(default_factory=Counter)
    wall_detected_left: Counter = field(default_factory=Counter)
    wall_detected_right: Counter = field(default_factory=Counter)
    detected_distances: FinkenReadings = field(default_factory=FinkenReadings)
    random_position: Vector3 = (0.0, 0.0, 0.0)


# --------------------------------------------------------------------------- PID


class PIDController:
    """The spec's PID controller, stepped once per control step of ``dt`` seconds.

    ``adjust(error)`` adds ``error·dt`` to the integral and returns
    ``p·error + i·integral + d·derivative`` with ``derivative = (error − previous)/dt``,
    except that the derivative is 0 while the previous error is exactly 0 — the spec
    treats 0 as "no valid previous error", so the first step (and every step after an
    error of exactly 0) has no derivative kick. ``adjust(None)`` resets the controller
    and returns 0.
    """

    def __init__(self, p: float, i: float = 0.0, d: float = 0.0, dt: float = 0.05) -> None:
        if not dt > 0:
            raise ValueError(f"dt = {dt} must be positive")
        self.p, self.i, self.d, self.dt = float(p), float(i), float(d), float(dt)
        self.integral = 0.0
        self.previous_error = 0.0

    @classmethod
    def from_config(cls, gains: PIDGains, dt: float = 0.05) -> PIDController:
        """A controller with the gains of ``cfg.pid.x`` (or y, z)."""
        return cls(gains.p, gains.i, gains.d, dt)

    def adjust(self, error: float | None) -> float:
        if error is None:
            self.integral = 0.0
            self.previous_error = 0.0
            return 0.0
        self.integral += error * self.dt
        derivative = 0.0 if self.previous_error == 0 else (error - self.previous_error) / self.dt
        self.previous_error = error
        return self.p * error + self.i * self.integral + self.d * derivative

    def __repr__(self) -> str:
        return (
            f"PIDController(p={self.p}, i={self.i}, d={self.d}, dt={self.dt}; "
            f"integral={self.integral}, previous_error={self.previous_error})"
        )


def adjust_parameter(error: float | None, pid: PIDController, limits: LimitsConfig) -> float:
    """The command for one control parameter: ``default + pid.adjust(error)`` clamped to [min, max].

    ``limits`` is ``cfg.pitch``, ``cfg.roll`` or ``cfg.throttle``. An error of ``None``
    resets the controller, so the command falls back to the default.
    """
    value = limits.default + pid.adjust(error)
    if value > limits.max:
        return limits.max
    if value < limits.min:
        return limits.min
    return value


def adjust_yaw(error: float | None, orientation: Orientation) -> float | None:
    """The yaw command (degrees) for a yaw error, or ``None`` to leave the yaw alone.

    ``orientation.yaw + error``, minus 90 when that exceeds 90 — the spec's way of
    "keeping its value between 0 and 90 degree". Since the sensors repeat every 90°, a
    quarter turn less points the same sensors at the wall. This is exactly the spec's
    rule, not a full wrap: a yaw already above 180 stays above 90.
    """
    if error is None:
        return None
    yaw = orientation.yaw + error
    return yaw - 90.0 if yaw > 90.0 else yaw


# --------------------------------------------------------------------------- detection


def is_distance_to_floor(
    distance: float | None, bottom_distance: float, angle: float, config: FloorDetectionConfig
) -> bool:
    """Whether a side reading is the floor seen by the lower edge of the sensor's cone.

    ``angle`` (degrees) is how far the sensor's axis is tilted toward the floor: −pitch
    for front, +pitch for back, −roll for left, +roll for right. The cone's lower edge
    then points ``45° − angle`` away from straight down and meets a floor
    ``bottom_distance`` below at ``bottom_distance / cos(45° − angle)``; the reading is
    the floor when it is within ``config.difference_range`` of that. As in the spec,
    ``bottom_distance`` is used as if it were vertical (no tilt correction; the range
    is wide enough instead). When the edge points at or above the horizon
    (cos ≤ 0) it cannot meet the floor and the answer is False.
    """
    if distance is None:
        return False
    cosine = math.cos((config.cone_half_angle - angle) * DEGREE)
    if cosine <= 0.0:
        return False
    return abs(distance - bottom_distance / cosine) < config.difference_range


def are_distances_to_wall(
    middle: float | None,
    left: float | None,
    right: float | None,
    counter: Counter,
    config: WallDetectionConfig,
) -> tuple[bool, bool]:
    """``(wall_detected, yaw_change_required)`` for one sensor and its two neighbours.

    A wall seen by the neighbours' cone edges at ``left`` and ``right`` makes a right
    triangle with them; the middle sensor, perpendicular to the wall, should then read
    its altitude ``left·right / √(left² + right²)``. A wall is detected when it does
    within ``config.difference_range`` (all three readings needed). ``counter.value``
    counts consecutive detections; once it exceeds
    ``config.yaw_change_required_interval`` a yaw change is required. The counter goes
    back to 0 whenever no wall is detected and when a yaw change is required.
    """
    wall_detected = yaw_change_required = False
    if middle is not None and left is not None and right is not None:
        hypotenuse = math.sqrt(left * left + right * right)
        altitude = left * right / hypotenuse if hypotenuse > 0.0 else 0.0
        if abs(middle - altitude) < config.difference_range:
            wall_detected = True
            counter.value += 1
            yaw_change_required = counter.value > config.yaw_change_required_interval
    if not wall_detected or yaw_change_required:
        counter.value = 0
    return wall_detected, yaw_change_required


def get_yaw_error(left: float, right: float) -> float:
    """The yaw change (degrees) that turns a wall seen at ``left`` and ``right`` square: atan2(left, right)."""
    return math.atan2(left, right) * RADIAN


# --------------------------------------------------------------------------- attraction


def get_attraction_repulsion_position(
    other_positions: Iterable[Sequence[float]],
    target_position: Sequence[float] | None,
    config: AttractionRepulsionConfig,
) -> Vector3:
    """The next relative position: w_cohesion·Σ xᵢ·(a − b·exp(−|xᵢ|²/c)) + w_target·a·target.

    Each object closer than the desired distance √(c·ln(b/a)) repels (its factor is
    negative), each farther one attracts; the target (``None`` = the origin) pulls with
    weight ``w_target·a``. Order of operations, for bit-identical reproductions: the
    sum runs over ``other_positions`` in the given order with ``|xᵢ|² = x² + y² + z²``;
    the sum is then multiplied by ``w_cohesion`` and ``target · (w_target · a)`` added.
    """
    a, b, c = config.a, config.b, config.c
    sx = sy = sz = 0.0
    for x, y, z in other_positions:
        factor = a - b * math.exp(-(x * x + y * y + z * z) / c)
        sx, sy, sz = sx + x * factor, sy + y * factor, sz + z * factor
    tx, ty, tz = (0.0, 0.0, 0.0) if target_position is None else target_position
    pull = config.w_target * a
    w = config.w_cohesion
    return (w * sx + tx * pull, w * sy + ty * pull, w * sz + tz * pull)


def desired_distance(config: AttractionRepulsionConfig) -> float:
    """The neighbour distance at which attraction and repulsion cancel: √(c·ln(b/a))."""
    return math.sqrt(config.c * math.log(config.b / config.a))


# --------------------------------------------------------------------------- one step

#: Object position in the relative frame for a reading ``d`` on each side.
_OBJECT_AXES: dict[str, Vector3] = {
    "front": (-1.0, 0.0, 0.0),
    "back": (1.0, 0.0, 0.0),
    "left": (0.0, -1.0, 0.0),
    "right": (0.0, 1.0, 0.0),
}

#: Random step per side for u < 0.5 and u ≥ 0.5: (axis index, low step, high step).
_RANDOM_STEPS: dict[str, tuple[int, float, float]] = {
    "front": (0, -1.0, 0.0),
    "back": (0, 0.0, 1.0),
    "left": (1, -1.0, 0.0),
    "right": (1, 0.0, 1.0),
}


def get_errors(
    orientation: Orientation,
    readings: FinkenReadings,
    context: SwarmContext,
    config: SwarmConfig,
    rng: np.random.Generator | None = None,
) -> Errors:
    """The errors one finken should compensate this step; updates ``context`` (the spec's ``getErrors``).

    Without a bottom reading everything is ``None`` and ``context`` is left exactly as
    it was (the step is not counted either). Otherwise, in this order:

    0. Side readings beyond ``readings.max_distance`` (if set) are dropped.
    1. Floor: each side reading is tested with :func:`is_distance_to_floor` at −pitch
       (front), +pitch (back), −roll (left), +roll (right); with
       ``floor_detection.tilt_compensation`` by the exact rule of
       :mod:`finken.swarm.tilt` against the height bottom·cos(pitch)·cos(roll).
    2. Walls: :func:`are_distances_to_wall` for front | left, right; back | left, right;
       left | front, back; right | front, back, each with its own counter.
    3. Yaw: ``get_yaw_error(left, right)`` if front or back requires a yaw change,
       else ``get_yaw_error(front, back)`` if left or right does, else ``None``.
    4. Objects: a side reading ``d`` becomes an object at front (−d, 0, 0), back
       (d, 0, 0), left (0, −d, 0), right (0, d, 0) unless its sensor sees the floor or
       a neighbouring sensor sees a wall (front/back are dropped when left or right
       sees a wall, left/right when front or back does). ``context.detected_distances``
       becomes exactly the kept side distances plus the bottom distance.
    5. z error = height.value − bottom (the compensated height with
       ``tilt_compensation``). The finken is *stable* when |z| <
       stability_range and no sensor requires a yaw change.
    6. Random position (see below), then x, y errors = the x, y components of
       ``get_attraction_repulsion_position(objects, context.random_position,
       cfg.attraction_repulsion)`` with objects in the order front, back, left, right.
    7. ``context.step`` grows by one.

    Random position. While unstable it is (0, 0, 0). While stable it is redrawn when
    ``context.step % update_interval == 0`` (tested before step 7, so the first call
    with a bottom reading, step 0, draws) and otherwise kept. A redraw takes exactly
    ``rng.random(4)`` — one uniform per side, order front, back, left, right, always
    all four — and starts from (0, 0, 0): for every *free* side, front adds −1 to x if
    u < 0.5 else 0; back adds 0 if u < 0.5 else 1; left adds −1 to y if u < 0.5 else
    0; right adds 0 if u < 0.5 else 1. x and y are then multiplied by
    ``object_detected_factor`` if any side has a reading at all, else by
    ``no_object_detected_factor``; z stays 0. With N finkens sharing one generator,
    the draws happen finken by finken in index order, which is what one
    ``rng.random((k, 4))`` over the k finkens due gives.

    Choices where the spec is not explicit:

    * A side is *free* when it has no kept object this step (``detected_distances``
      after step 4), following the spec ("generated from all directions, for which no
      objects were detected", objects being the kept readings), not when its raw
      reading is missing: a side that only sees the floor or a wall seen by a
      neighbour is free. The factor, by contrast, looks at the raw readings, as the
      spec says ("If nothing is detected from the sensors").
    * The random position is a target *relative* to the finken, in its own frame,
      held fixed between redraws (it is not reduced as the finken moves), so it acts
      as a steady pull of ``w_target·a·random_position`` for update_interval steps.
      It enters :func:`get_attraction_repulsion_position` as ``target_position``.
    * The spec says a finken "loosing height" is unstable; we use |z| ≥
      stability_range, i.e. too high counts as well (the config's band).
    * The spec multiplies by a factor only "if nothing is detected"; its own defaults
      also have ``object_detected_factor`` (docs/original-model.md), used otherwise.
    * The step counter counts only calls with a bottom reading (the context is left as
      it was without one); the original counted every control step.

    ``rng`` should be the simulation's seeded generator; ``None`` uses a fresh,
    unseeded one (not reproducible).
    """
    bottom = readings.bottom
    if bottom is None:
        return Errors()
    limit = config.readings.max_distance
    d = {side: getattr(readings, side) for side in SIDES}
    if limit is not None:
        d = {side: None if value is None or value > limit else value for side, value in d.items()}

    fd = config.floor_detection
    if fd.tilt_compensation:
        height = tilt_compensated_height(bottom, orientation.pitch, orientation.roll)
        downs = dict(zip(SIDES, side_down_cosines(orientation.pitch, orientation.roll), strict=True))
        floor = {
            side: d[side] is not None
            and is_distance_to_floor_tilted(d[side], height, downs[side], fd.cone_half_angle, fd.difference_range)
            for side in SIDES
        }
    else:
        height = bottom
        angles = {
            "front": -orientation.pitch,
            "back": orientation.pitch,
            "left": -orientation.roll,
            "right": orientation.roll,
        }
        floor = {side: is_distance_to_floor(d[side], bottom, angles[side], fd) for side in SIDES}

    wall_cfg = config.wall_detection
    wall_front, yaw_front = are_distances_to_wall(
        d["front"], d["left"], d["right"], context.wall_detected_front, wall_cfg
    )
    wall_back, yaw_back = are_distances_to_wall(d["back"], d["left"], d["right"], context.wall_detected_back, wall_cfg)
    wall_left, yaw_left = are_distances_to_wall(d["left"], d["front"], d["back"], context.wall_detected_left, wall_cfg)
    wall_right, yaw_right = are_distances_to_wall(
        d["right"], d["front"], d["back"], context.wall_detected_right, wall_cfg
    )

    yaw: float | None = None
    if yaw_front or yaw_back:
        yaw = get_yaw_error(d["left"], d["right"])
    elif yaw_left or yaw_right:
        yaw = get_yaw_error(d["front"], d["back"])

    wall_beside = {
        "front": wall_left or wall_right,
        "back": wall_left or wall_right,
        "left": wall_front or wall_back,
        "right": wall_front or wall_back,
    }
    kept = {side: d[side] for side in SIDES if d[side] is not None and not (floor[side] or wall_beside[side])}
    objects = [tuple(axis * kept[side] for axis in _OBJECT_AXES[side]) for side in kept]
    context.detected_distances = FinkenReadings(bottom=bottom, **kept)

    z = config.height.value - height
    yaw_change_required = yaw_front or yaw_back or yaw_left or yaw_right
    stable = abs(z) < config.height.stability_range and not yaw_change_required
    if not stable:
        context.random_position = (0.0, 0.0, 0.0)
    elif context.step % config.random_position.update_interval == 0:
        any_reading = any(value is not None for value in d.values())
        context.random_position = _draw_random_position(
            free=[side not in kept for side in SIDES],
            factor=(
                config.random_position.object_detected_factor
                if any_reading
                else config.random_position.no_object_detected_factor
            ),
            rng=rng if rng is not None else np.random.default_rng(),
        )

    x, y, _ = get_attraction_repulsion_position(objects, context.random_position, config.attraction_repulsion)
    context.step += 1
    return Errors(x=x, y=y, z=z, yaw=yaw)


def _draw_random_position(free: Sequence[bool], factor: float, rng: np.random.Generator) -> Vector3:
    """A new random target: one uniform per side (all four, always), a step on free sides."""
    u = rng.random(4)
    position = [0.0, 0.0]
    for side, is_free, value in zip(SIDES, free, u, strict=True):
        if is_free:
            axis, low, high = _RANDOM_STEPS[side]
            position[axis] += low if value < 0.5 else high
    return (position[0] * factor, position[1] * factor, 0.0)


# --------------------------------------------------------------------------- metrics


def sse(
    distances: Iterable[FinkenReadings | Mapping[str, float | None]],
    config: AttractionRepulsionConfig,
) -> float:
    """The spec's SSE: Σ (desired − actual)² over every kept side distance of every finken.

    ``distances`` holds each finken's ``context.detected_distances`` (a
    :class:`FinkenReadings` or a mapping with the side names); the bottom distance is not a
    neighbour distance and is left out. desired = √(c·ln(b/a)). The sum runs finken
    by finken, sides in the order front, back, left, right.
    """
    desired = desired_distance(config)
    total = 0.0
    for actual in _side_distances(distances):
        total += (desired - actual) ** 2
    return total


def mse(
    distances: Iterable[FinkenReadings | Mapping[str, float | None]],
    config: AttractionRepulsionConfig,
) -> float:
    """:func:`sse` divided by the number of distances in it; NaN when there are none."""
    distances = list(distances)
    count = sum(1 for _ in _side_distances(distances))
    return sse(distances, config) / count if count else math.nan


def _side_distances(
    distances: Iterable[FinkenReadings | Mapping[str, float | None]],
) -> Iterable[float]:
    for item in distances:
        for side in SIDES:
            value = item.get(side) if isinstance(item, Mapping) else getattr(item, side)
            if value is not None and not math.isnan(value):
                yield float(value)
