"""Landscape searching: the report's ``move()`` and two better searches, for all finkens at once.

Every class here is a :class:`~finken.simulation.Simulation` controller, like
:class:`~finken.swarm.behaviour.SwarmBehaviour`: called once per 50 ms control step,
it reads every finken's state, side sensors and floor colour sensor, and sets every
finken's pitch, roll and throttle (the yaw command is left where it is). Random
draws come only from the simulation's seeded ``sim.rng``. Arrays have one row per
finken in ``sim.ids`` order; NaN means "nothing" (the spec's nil).

Common to all three (the report's flight control, docs/original-model.md's landscape row)
    * **Absolute-position PIDs.** Each finken flies toward a *target*: an absolute
      position in the world (x, y). Whenever the behaviour chooses a new target it
      is ``current position + offset``, the offset (computed in the finken's own
      frame: front −x, back +x, left −y, right +y) rotated to the world by the
      finken's yaw. Between choices the target stays where it is in the world.
      Every step the error ``target − position`` is rotated back into the finken's
      frame (by the yaw; tilt ignored) and PIDs (p 6, i 0, d 8, the spec's PID
      semantics, see :class:`~finken.swarm.functions.PIDController`) turn its x
      component into pitch and its y component into roll, each clipped to ±10°. So a
      target behind (+x) gives positive pitch, one to the right (+y) positive roll
      (:mod:`finken.frames`).
    * **Height.** A vertical-velocity PID (p 1, i 0, d 1): the wanted climb rate is
      the height error ``1.5 m − z`` (1/s), the PID's error is wanted minus measured
      vertical speed, and the throttle is ``50 + output`` clipped to 0 … 100 %.
      Without an integral this loop sags while the finken leans (a 10° tilt needs
      0.76 % more throttle, i.e. 0.76 m of height error), so the finkens fly a little
      below 1.5 m, the more the jerkier their walk.
      A new target is a step in the PID's error, so the d part kicks the command to
      the ±10° limit for a step; that is the spec's PID, kept as it is.
    * **Side sensors.** The four side readings are filtered as the swarm behaviour
      does (:func:`finken.swarm.functions.get_errors`, steps 1, 2 and 4): a reading
      that is the floor seen by the cone's lower edge is dropped
      (:func:`~finken.swarm.functions.is_distance_to_floor`, range 0.15 m), and so is
      a reading beside a sensor that sees a wall square on
      (:func:`~finken.swarm.functions.are_distances_to_wall`, range 0.05 m; there is
      no yaw turning here). A kept reading ``d`` is an object at front (−d, 0, 0),
      back (d, 0, 0), left (0, −d, 0) or right (0, d, 0).

:class:`SpecSearch` — the report's ``move()`` as we read it
    Per finken and control step ("iteration"):

    1. ``gradient = 1 − lightness`` from the 1-pixel floor camera
       (:class:`~finken.sensors.colour.ColourSensor`).
    2. The objects are the kept side readings.
    3. If there is an old direction and ``gradient − oldGradient < 0`` (the floor got
       lighter since the last step), the objects are *replaced* by the old direction
       (the report's ``otherObjectpositions = oldDirection``) and count as detected.
    4. If nothing is detected and the iteration number is a multiple of 5 (the
       first iteration included), the objects are one random point 2 m away toward
       front, back, left or right (one ``sim.rng.integers(4)`` per such finken, rows
       in order).
    5. If there are objects, the offset is the attraction–repulsion sum
       Σ xᵢ·(a − b·e^{−|xᵢ|²/c}) with a 0.4, b 0.5, c 4
       (:func:`~finken.swarm.functions.get_attraction_repulsion_position` with
       w_cohesion 1 and no target, as the landscape script has no weights) and the
       target becomes position + offset (rotated to the world); the objects become
       the old direction. A random point 2 m away gives an offset of
       2·(0.4 − 0.5/e) = 0.43 m; objects nearer than √(c·ln(b/a)) = 0.945 m repel,
       farther ones — walls included — attract.
    6. Without objects the target is kept (that is what keeps the flight steady
       between the 5th iterations). ``oldGradient`` becomes this step's gradient.

    Readings of the spec where it is not explicit: the old direction is the last
    *non-empty* list of objects (an empty list would stop the finken on the next
    lighter step, which is not the stated intent "sticks to its current
    direction"); the objects of step 3 are relative positions, so re-applying them
    re-aims the target the same offset ahead of the finken — it keeps its heading
    for as long as the floor keeps getting lighter, which is what the report says
    the code is for. Walls are objects like any other, as in the swarm.

:class:`GradientSearch` — the 3 × 3 camera (the report's first proposal)
    A :class:`~finken.sensors.colour.PatchSensor` (pixels 0.1 m apart) gives the
    lightness gradient ∇L in the world frame. Where it is clear (|∇L| ≥
    ``min_gradient`` = 0.02 per metre, about one grey level across the patch), the
    target is re-aimed every step to position + ``gain``·∇L (gain 2 m²), at most
    ``max_step`` (0.5 m) away: the finken flies up the slope and slows down where
    the slope flattens, so it settles on a maximum instead of passing it. On a flat
    floor it falls back to the spec's walk (steps 3 and 4: keep the direction while
    lighter, else a random point 2 m away every 5th iteration). Side readings only
    *repel*: the swarm's attraction–repulsion (a 1, b 4, c 1.5) clipped to its
    negative part, so only objects nearer than √(1.5·ln 4) = 1.44 m count and push
    it away; the spec's attraction toward every wall it sees would pull it off a
    goal near a wall.

:class:`SwarmSearch` — several finkens searching together (the second proposal)
    Every finken has the spec's 1-pixel camera and the spec's search (steps 1, 3, 4,
    5, 6: keep the direction while lighter, a random point 2 m away every 5th
    iteration otherwise), with one change: seeing a neighbour does not stop the
    walk. The side readings instead drive the swarm's attraction–repulsion
    (:data:`SWARM_ATTRACTION`: a 1, b 4, c 1.5, w_cohesion 0.8) clipped to its
    repulsive part, added to the offset whenever it is non-zero: finkens nearer than
    1.44 m push each other apart, farther ones do not attract. Why not the spec's
    move() as is for several finkens: its a, b, c attract every neighbour farther
    than 0.945 m and, while a neighbour is seen, no random step is drawn — four spec
    finkens gather into one clump about 1 m apart and search like one (tested); the
    swarm's full cohesion would gather them too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..floor import FloorTexture
from ..pid import PIDArray, PIDGains
from ..sensors.colour import DEFAULT_SPACING, ColourSensor, PatchSensor
from ..simulation import rows_by_id
from ..swarm.config import AttractionRepulsionConfig
from ..swarm.functions import CONE_HALF_ANGLE

FRONT, BACK, LEFT, RIGHT = range(4)
#: Each side sensor's two neighbours in the wall test (front: left, right; …).
_NEIGHBOUR_A = np.array([LEFT, LEFT, FRONT, FRONT])
_NEIGHBOUR_B = np.array([RIGHT, RIGHT, BACK, BACK])
#: Unit vectors (relative frame) of the four sides: front −x, back +x, left −y, right +y.
SIDE_AXES = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 1.0, 0.0]])

#: The landscape script's attraction–repulsion constants (no weights: plain sum).
LANDSCAPE_ATTRACTION = AttractionRepulsionConfig(a=0.4, b=0.5, c=4.0, w_cohesion=1.0, w_target=0.0)
#: The swarm's constants (spec defaults) used by :class:`SwarmSearch` to keep apart.
SWARM_ATTRACTION = AttractionRepulsionConfig()


@dataclass(frozen=True)
class LandscapeConfig:
    """The report's landscape flight constants (docs/original-model.md, landscape row)."""

    height: float = 1.5
    pid_x: PIDGains = PIDGains(6.0, 0.0, 8.0)
    pid_y: PIDGains = PIDGains(6.0, 0.0, 8.0)
    pid_z: PIDGains = PIDGains(1.0, 0.0, 1.0)  # vertical velocity
    tilt_limit: float = 10.0  # degrees, pitch and roll
    throttle_default: float = 50.0
    throttle_min: float = 0.0
    throttle_max: float = 100.0
    attraction: AttractionRepulsionConfig = LANDSCAPE_ATTRACTION
    random_step: float = 2.0  # metres: the random point's distance
    random_interval: int = 5  # iterations
    floor_difference_range: float = 0.15
    wall_difference_range: float = 0.05


# --------------------------------------------------------------------------- building blocks


def side_objects(orientation: np.ndarray, distances: np.ndarray, config: LandscapeConfig) -> np.ndarray:
    """Kept side distances (n, 4), NaN where dropped: the swarm's floor and wall filters.

    ``orientation`` (n, 3) pitch, roll, yaw in degrees; ``distances`` (n, 5) front,
    back, left, right, bottom. Same tests as :func:`finken.swarm.behaviour.get_errors`
    (floor: |d − bottom/cos(45° − tilt)| < range; wall: the middle reading is the
    altitude of its neighbours' right triangle within range), without counters.
    """
    side, bottom = distances[:, :4], distances[:, 4]
    has = ~np.isnan(side)
    pitch, roll = orientation[:, 0], orientation[:, 1]
    angle = np.stack([-pitch, pitch, -roll, roll], axis=-1)
    cosine = np.cos(np.radians(CONE_HALF_ANGLE - angle))
    with np.errstate(divide="ignore", invalid="ignore"):
        floor = (
            has
            & ~np.isnan(bottom)[:, None]
            & (cosine > 0.0)
            & (np.abs(side - bottom[:, None] / cosine) < config.floor_difference_range)
        )
        a, b = side[:, _NEIGHBOUR_A], side[:, _NEIGHBOUR_B]
        hypotenuse = np.sqrt(a * a + b * b)
        altitude = np.where(hypotenuse > 0.0, a * b / hypotenuse, 0.0)
        wall = has & ~np.isnan(a) & ~np.isnan(b) & (np.abs(side - altitude) < config.wall_difference_range)
    wall_fb = wall[:, FRONT] | wall[:, BACK]
    wall_lr = wall[:, LEFT] | wall[:, RIGHT]
    beside = np.stack([wall_lr, wall_lr, wall_fb, wall_fb], axis=-1)
    return np.where(has & ~floor & ~beside, side, np.nan)


def objects_from_distances(kept: np.ndarray) -> np.ndarray:
    """Object positions (n, 4, 3) in the relative frame from kept side distances (NaN rows: none)."""
    return kept[:, :, None] * SIDE_AXES[None]


def attraction_repulsion(
    objects: np.ndarray, config: AttractionRepulsionConfig, repulsive_only: bool = False
) -> np.ndarray:
    """w_cohesion·Σ xᵢ·(a − b·e^{−|xᵢ|²/c}) over objects (n, k, 3), NaN rows skipped → (n, 3).

    The sum of :func:`~finken.swarm.functions.get_attraction_repulsion_position`
    without a target, in the same order of operations (tested equal). With
    ``repulsive_only`` the factor is clipped at 0: only objects nearer than the
    desired distance √(c·ln(b/a)) count, and they push.
    """
    valid = ~np.isnan(objects[..., 0])
    x = np.where(valid[..., None], objects, 0.0)
    factor = config.a - config.b * np.exp(
        -(x[..., 0] * x[..., 0] + x[..., 1] * x[..., 1] + x[..., 2] * x[..., 2]) / config.c
    )
    if repulsive_only:
        factor = np.minimum(factor, 0.0)
    terms = np.where(valid[..., None], x * factor[..., None], 0.0)
    total = np.zeros(objects.shape[:1] + (3,))
    for k in range(objects.shape[1]):  # left to right, as the reference sums
        total = total + terms[:, k]
    return config.w_cohesion * total


def rotate_yaw(vectors: np.ndarray, yaw_deg: np.ndarray) -> np.ndarray:
    """Rotate (n, 2) vectors by the yaw (body → world); use −yaw for world → body."""
    yaw = np.radians(yaw_deg)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * vectors[:, 0] - s * vectors[:, 1], s * vectors[:, 0] + c * vectors[:, 1]], axis=-1)


def random_points(rng: np.random.Generator, count: int, distance: float) -> np.ndarray:
    """``count`` random objects (count, 1, 3): ``distance`` toward front, back, left or right."""
    side = rng.integers(4, size=count)
    return (distance * SIDE_AXES[side])[:, None, :]


# --------------------------------------------------------------------------- the controllers


@dataclass
class SearchMemory:
    """What every finken remembers between steps, one row per finken (``ids``)."""

    ids: np.ndarray
    iteration: np.ndarray  # (n,) control steps so far
    target: np.ndarray  # (n, 2) world x, y; NaN until the first step
    old_gradient: np.ndarray  # (n,) NaN: none yet
    old_direction: np.ndarray  # (n, k, 3) relative objects; all NaN: none yet
    lightness: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (n,) last reading

    @classmethod
    def empty(cls, ids: np.ndarray, slots: int = 4) -> SearchMemory:
        n = len(ids)
        return cls(
            ids.copy(),
            np.zeros(n, dtype=np.int64),
            np.full((n, 2), np.nan),
            np.full(n, np.nan),
            np.full((n, slots, 3), np.nan),
            np.full(n, np.nan),
        )

    def follow(self, ids: np.ndarray) -> tuple[SearchMemory, np.ndarray, np.ndarray]:
        """Memory for a new set of finkens; also (rows into the old memory, which rows are known)."""
        rows, known = rows_by_id(self.ids, ids)
        if np.array_equal(ids, self.ids):
            return self, rows, known
        fresh = SearchMemory.empty(ids, self.old_direction.shape[1])
        for name in ("iteration", "target", "old_gradient", "old_direction", "lightness"):
            getattr(fresh, name)[known] = getattr(self, name)[rows[known]]
        return fresh, rows, known


class _Search:
    """Flight control shared by the searches; subclasses choose targets in :meth:`update`."""

    name = "search"

    def __init__(self, texture: FloorTexture, config: LandscapeConfig | None = None) -> None:
        self.texture = texture
        self.config = config if config is not None else LandscapeConfig()
        self.sensor = ColourSensor(texture)
        self.memory = SearchMemory.empty(np.zeros(0, dtype=np.int64))
        self._pids: list[PIDArray] | None = None

    @property
    def lightness(self) -> np.ndarray:
        """(n,) the floor lightness each finken read in the last step."""
        return self.memory.lightness

    def _follow(self, sim) -> None:
        cfg = self.config
        if self._pids is None:
            self._pids = [PIDArray(g, sim.control_dt) for g in (cfg.pid_x, cfg.pid_y, cfg.pid_z)]
        self.memory, rows, known = self.memory.follow(sim.ids)
        if len(self._pids[0].integral) != len(known) or not known.all():
            for pid in self._pids:
                pid.take(rows, known)

    def __call__(self, sim) -> None:
        self._follow(sim)
        memory, cfg = self.memory, self.config
        state = sim.state
        position = state.positions[:, :2]
        fresh = np.isnan(memory.target[:, 0])
        memory.target[fresh] = position[fresh]
        kept = side_objects(state.orientation, sim.sense().distances, cfg)
        self.update(sim, state, kept)
        memory.iteration += 1

        error_body = rotate_yaw(memory.target - position, -state.yaw)
        limit = cfg.tilt_limit
        pitch = np.clip(self._pids[0].adjust(error_body[:, 0]), -limit, limit)
        roll = np.clip(self._pids[1].adjust(error_body[:, 1]), -limit, limit)
        climb = cfg.height - state.positions[:, 2]
        throttle = np.clip(
            cfg.throttle_default + self._pids[2].adjust(climb - state.velocities[:, 2]),
            cfg.throttle_min,
            cfg.throttle_max,
        )
        sim.set_commands(pitch=pitch, roll=roll, throttle=throttle)

    def update(self, sim, state, kept: np.ndarray) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    # shared by the searches: the spec's floor rule and random walk (steps 1, 3, 4)
    def _spec_objects(self, sim, lightness: np.ndarray, objects: np.ndarray, detected: np.ndarray):
        """Steps 3 and 4 of the spec's move(): old direction while lighter, else a random point."""
        memory, cfg = self.memory, self.config
        gradient = 1.0 - lightness
        has_old = ~np.isnan(memory.old_direction[:, :, 0]).all(axis=1)
        lighter = has_old & (gradient - memory.old_gradient < 0)  # NaN old gradient: False
        objects = np.where(lighter[:, None, None], memory.old_direction, objects)
        detected = detected | lighter
        due = np.flatnonzero(~detected & (memory.iteration % cfg.random_interval == 0))
        if len(due):
            objects[due] = np.nan
            objects[due, :1] = random_points(sim.rng, len(due), cfg.random_step)
        memory.old_gradient = gradient
        return objects, lighter, due

    def _aim(self, state, offset_body: np.ndarray, rows: np.ndarray) -> None:
        """Targets of ``rows`` := position + offset (relative frame, rotated to the world)."""
        if rows.dtype == bool:
            rows = np.flatnonzero(rows)
        if len(rows):
            world = rotate_yaw(offset_body[rows, :2], state.yaw[rows])
            self.memory.target[rows] = state.positions[rows, :2] + world


class SpecSearch(_Search):
    """The report's ``move()``: 1-pixel camera, random walk, keep going while lighter (module docs)."""

    name = "spec"

    def update(self, sim, state, kept: np.ndarray) -> None:
        memory = self.memory
        lightness = self.sensor.read(sim)
        memory.lightness = lightness
        objects = objects_from_distances(kept)
        detected = ~np.isnan(kept).all(axis=1)
        objects, _lighter, _due = self._spec_objects(sim, lightness, objects, detected)
        has = ~np.isnan(objects[:, :, 0]).all(axis=1)
        offset = attraction_repulsion(objects, self.config.attraction)
        self._aim(state, offset, has)
        memory.old_direction[has] = objects[has]


class GradientSearch(_Search):
    """The 3 × 3 camera: fly up the measured lightness gradient (module docs)."""

    name = "gradient"

    def __init__(
        self,
        texture: FloorTexture,
        config: LandscapeConfig | None = None,
        *,
        spacing: float = DEFAULT_SPACING,
        gain: float = 2.0,
        max_step: float = 0.5,
        min_gradient: float = 0.02,
        separation: AttractionRepulsionConfig = SWARM_ATTRACTION,
    ) -> None:
        super().__init__(texture, config)
        self.sensor = PatchSensor(texture, spacing)
        self.gain, self.max_step, self.min_gradient = float(gain), float(max_step), float(min_gradient)
        self.separation = separation

    def update(self, sim, state, kept: np.ndarray) -> None:
        memory = self.memory
        lightness, gradient = self.sensor.gradient(sim)
        memory.lightness = lightness
        none = np.full(memory.old_direction.shape, np.nan)
        slope = np.hypot(gradient[:, 0], gradient[:, 1])
        clear = slope >= self.min_gradient
        # flat floor: the spec's walk (old direction while lighter, a random point every 5th step)
        objects, _lighter, _due = self._spec_objects(sim, lightness, none, clear)
        walking = ~np.isnan(objects[:, :, 0]).all(axis=1) & ~clear
        offset = attraction_repulsion(objects, self.config.attraction)
        # clear slope: up the gradient, gain·∇L but at most max_step (world → relative frame)
        step = self.gain * gradient * np.minimum(1.0, self.max_step / np.maximum(self.gain * slope, 1e-12))[:, None]
        offset[clear, :2] = rotate_yaw(step[clear], -state.yaw[clear])
        push = attraction_repulsion(objects_from_distances(kept), self.separation, repulsive_only=True)
        pushed = np.any(push != 0.0, axis=1)
        aim = clear | walking | pushed
        self._aim(state, offset + push, aim)
        memory.old_direction[walking] = objects[walking]


class SwarmSearch(_Search):
    """Several finkens, each with the spec's search, kept apart by the swarm's repulsion (module docs)."""

    name = "swarm"

    def __init__(
        self,
        texture: FloorTexture,
        config: LandscapeConfig | None = None,
        *,
        separation: AttractionRepulsionConfig = SWARM_ATTRACTION,
    ) -> None:
        super().__init__(texture, config)
        self.separation = separation

    def update(self, sim, state, kept: np.ndarray) -> None:
        memory = self.memory
        lightness = self.sensor.read(sim)
        memory.lightness = lightness
        none = np.full(memory.old_direction.shape, np.nan)
        objects, _lighter, _due = self._spec_objects(sim, lightness, none, np.zeros(len(kept), dtype=bool))
        searching = ~np.isnan(objects[:, :, 0]).all(axis=1)
        offset = attraction_repulsion(objects, self.config.attraction)
        push = attraction_repulsion(objects_from_distances(kept), self.separation, repulsive_only=True)
        pushed = np.any(push != 0.0, axis=1)
        self._aim(state, offset + push, searching | pushed)
        memory.old_direction[searching] = objects[searching]


STRATEGIES = {"spec": SpecSearch, "gradient": GradientSearch, "swarm": SwarmSearch}
