"""The MuJoCo world of a scene: the static room plus a pool of finken bodies.

Finkens are free rigid bodies held in *slots*. The world is compiled for a capacity
of slots; a slot that holds no finken is *parked*: far below the floor, its collision
sphere switched off, its weight carried by an applied force, so it never moves and
never touches anything. Adding a finken fills a parked slot (no recompilation);
only when the pool is full is the model rebuilt, with room to spare, and every
existing body's state (positions, velocities, solver warm start) copied over bit
for bit. Rotor forces are written straight into ``qfrc_applied``: MuJoCo's site
actuators cost far more with many finkens (docs/architecture.md).

Layout: every body has exactly one free joint, so ``qpos`` is (capacity, 7) —
position, quaternion (w, x, y, z) — and ``qvel``/``qfrc_applied`` are (capacity, 6):
world-frame linear, then **body-frame** angular components (MuJoCo's convention for
free joints). That is why body torques need no rotation while thrust does.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .airframe import GRAVITY, Airframe
from .scene import Scene

PARKING_DEPTH = -100.0
PARKING_SPACING = 1.0


def _num(*values: float) -> str:
    """Numbers for MJCF attributes, written with full precision."""
    return " ".join(f"{float(v):.17g}" for v in values)


def _room_geoms(scene: Scene) -> str:
    lo, hi = scene.wall_boxes()
    walls = "\n".join(
        f'<geom name="wall{k}" type="box" pos="{_num(*(low + high) / 2)}" size="{_num(*(high - low) / 2)}"/>'
        for k, (low, high) in enumerate(zip(lo, hi, strict=True))
    )
    fx, fy = scene.floor_size
    return f'<geom name="floor" type="plane" size="{_num(fx / 2, fy / 2, 0.1)}"/>\n{walls}'


def build_model(scene: Scene, airframe: Airframe, physics_dt: float, capacity: int) -> mujoco.MjModel:
    """Compile the room and ``capacity`` parked finken slots."""
    body = (
        f'<freejoint/><inertial pos="0 0 0" mass="{_num(airframe.mass)}" diaginertia="{_num(*airframe.inertia)}"/>'
        f'<geom type="sphere" size="{_num(airframe.collision_radius)}" contype="0" conaffinity="0"/></body>'
    )
    bodies = "\n".join(f'<body name="slot{k}" pos="{_num(*parking_position(k))}">{body}' for k in range(capacity))
    # Broad phase needs O(ngeom²) bytes of scratch memory; give MuJoCo room for it.
    ngeom = capacity + 5
    memory_mb = 16 + math.ceil(3 * ngeom * ngeom / 2**20) + capacity // 50
    xml = f"""<mujoco model="finken">
  <size memory="{memory_mb}M"/>
  <option timestep="{_num(physics_dt)}" gravity="0 0 {_num(-GRAVITY)}" integrator="Euler"/>
  <worldbody>
{_room_geoms(scene)}
{bodies}
  </worldbody>
</mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def parking_position(slot: int) -> np.ndarray:
    """A distinct spot far below the floor for an empty slot."""
    side = 64
    return np.array([(slot % side) * PARKING_SPACING, (slot // side) * PARKING_SPACING, PARKING_DEPTH])


class PhysicsWorld:
    """The MuJoCo model and data, with views of the per-slot state."""

    def __init__(self, scene: Scene, airframe: Airframe, physics_dt: float, capacity: int = 0) -> None:
        self.scene = scene
        self.airframe = airframe
        self.physics_dt = physics_dt
        self.active = np.zeros(0, dtype=bool)
        self._compile(capacity)

    # ------------------------------------------------------------------ layout
    @property
    def capacity(self) -> int:
        return len(self.active)

    def _compile(self, capacity: int) -> None:
        model = build_model(self.scene, self.airframe, self.physics_dt, capacity)
        data = mujoco.MjData(model)
        old = getattr(self, "data", None)
        n_old = self.capacity
        if old is not None:
            data.time = old.time  # also when the pool was empty: simulated time goes on
        if old is not None and n_old:
            data.qpos[: 7 * n_old] = old.qpos
            data.qvel[: 6 * n_old] = old.qvel
            data.qacc_warmstart[: 6 * n_old] = old.qacc_warmstart
        self.model, self.data = model, data
        self._bind_views()
        self.geom_of_slot = np.arange(capacity) + model.ngeom - capacity
        grow = capacity - n_old
        self.active = np.concatenate([self.active, np.zeros(grow, dtype=bool)])
        self._set_collisions(np.flatnonzero(self.active), True)
        mujoco.mj_forward(model, data)

    def _bind_views(self) -> None:
        """One row per slot, as views of MuJoCo's own arrays (writes go straight into the physics)."""
        data = self.data
        capacity = data.qpos.size // 7
        self.qpos = data.qpos.reshape(capacity, 7)
        self.qvel = data.qvel.reshape(capacity, 6)
        self.qfrc = data.qfrc_applied.reshape(capacity, 6)

    # A pickled world (a checkpoint, :mod:`finken.checkpoint`) carries MjModel and MjData,
    # which pickle exactly; the views are not pickled but bound again to the loaded data.
    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        for name in ("qpos", "qvel", "qfrc"):
            state.pop(name, None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind_views()

    def reserve(self, capacity: int) -> None:
        """Make room for at least ``capacity`` slots (rebuilding the model if needed)."""
        if capacity > self.capacity:
            self._compile(capacity)

    def free_slots(self, count: int) -> np.ndarray:
        """``count`` empty slots, growing the pool by half again when it is full."""
        free = np.flatnonzero(~self.active)
        if len(free) < count:
            needed = self.capacity + count - len(free)
            self.reserve(max(needed, int(self.capacity * 1.5), 4))
            free = np.flatnonzero(~self.active)
        return free[:count]

    def _set_collisions(self, slots: np.ndarray, on: bool) -> None:
        """Switch slots' collision spheres on or off (MuJoCo also filters per body)."""
        geoms, bodies = self.geom_of_slot[slots], np.asarray(slots) + 1
        for table in (self.model.geom_contype, self.model.geom_conaffinity):
            table[geoms] = int(on)
        for table in (self.model.body_contype, self.model.body_conaffinity):
            table[bodies] = int(on)

    # -------------------------------------------------------- fill and empty
    def activate(self, slots: np.ndarray, positions: np.ndarray, quats: np.ndarray) -> None:
        self.qpos[slots, :3] = positions
        self.qpos[slots, 3:] = quats
        self.qvel[slots] = 0.0
        self.data.qacc_warmstart.reshape(-1, 6)[slots] = 0.0
        self.active[slots] = True
        self._set_collisions(slots, True)

    def park(self, slots: np.ndarray) -> None:
        for slot in np.atleast_1d(slots):
            self.qpos[slot, :3] = parking_position(int(slot))
        self.qpos[slots, 3:] = (1.0, 0.0, 0.0, 0.0)
        self.qvel[slots] = 0.0
        self.data.qacc_warmstart.reshape(-1, 6)[slots] = 0.0
        self.active[slots] = False
        self._set_collisions(slots, False)

    # ------------------------------------------------------------------ step
    def step(self, substeps: int) -> None:
        """Advance ``substeps`` physics steps with the forces in ``qfrc`` held.

        As in V-REP, the airframe sets the wrench once per control step. Torques are
        body-frame (exact as the body turns); thrust and drag are world-frame as of the
        step's start. Over one 50 ms step the up axis turns well under a degree in
        normal flight and the drag's time constant is ~2 s, so holding them is
        accurate, and MuJoCo runs all substeps in one call.
        """
        mujoco.mj_step(self.model, self.data, nstep=substeps)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def contact_pairs(self) -> np.ndarray:
        """Slots in contact right now, as (k, 2) with −1 for the floor or a wall."""
        n = self.data.ncon
        if n == 0:
            return np.zeros((0, 2), dtype=np.int64)
        geoms = np.array(self.data.contact.geom[:n])
        first_slot_geom = self.model.ngeom - self.capacity
        slots = np.where(geoms >= first_slot_geom, geoms - first_slot_geom, -1)
        return slots
