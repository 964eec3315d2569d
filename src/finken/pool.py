"""Models of large finken pools in linear time, equal byte for byte to MuJoCo's compile.

MuJoCo's compiler is quadratic in the number of bodies: its model builder rebuilds
its element lists for every body and geom the parser adds, and ``mj_setConst``
computes every free body's and free joint's inverse weight from dense 6 × nv
Jacobians (nbody × nv work). At 10,000 slots that is ~36 s. A pool, though, is the
room followed by one slot repeated, so every array of the compiled model is a fixed
part (the world body, the room's geoms) followed by one block per slot whose numbers
are affine in the slot index and the capacity (addresses shift by a slot's size per
slot). :class:`PoolWriter` compiles pools of 2 and 3 slots, reads that structure
off them, and writes the model of any capacity as a binary MJB, which MuJoCo loads
without compiling. What is not affine is computed as the compiler computes it: the
parking positions, the sums over all slots (the world's subtree mass and the
model statistics, whose ``meaninertia`` scales the constraint solver's tolerance),
the world body's slot in the name hash map and the world's row of the body-dof
sparsity pattern.

The writer checks itself before it is used: the model it writes for
:data:`CHECK_CAPACITY` slots must equal MuJoCo's own compile byte for byte
(``mj_saveModel``); if not (another MuJoCo version lays its model out differently),
:attr:`PoolWriter.valid` is False and callers compile instead. The tests compare
pools of thousands of slots the same way.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np
from mujoco.introspect import structs

#: Pools up to this size are compiled by MuJoCo (fast enough); larger ones are written.
CHECK_CAPACITY = 70  # > 64 slots: covers a wrap of the parking grid's rows

_HEADER_BYTES = 5 * 4  # ID, sizeof(mjtNum), number of sizes, version, number of pointers
_FIELDS = structs.STRUCTS["mjModel"].fields
#: mjModel's size fields and pointer arrays in MJB order (the order of mjxmacro.h).
SIZE_NAMES = [f.name for f in _FIELDS if getattr(f.type, "name", None) == "mjtSize"]
ARRAY_NAMES = [f.name for f in _FIELDS if type(f.type).__name__ == "PointerType" and f.name != "buffer"]
#: Arrays the writer computes itself instead of extrapolating.
_COMPUTED = {"body_pos", "qpos0", "qpos_spring", "body_subtreemass", "B_colind", "names_map"}


def save(model: mujoco.MjModel) -> bytes:
    """The model as MJB bytes."""
    buffer = np.zeros(mujoco.mj_sizeModel(model), np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    return buffer.tobytes()


def _array(model: mujoco.MjModel, name: str) -> np.ndarray:
    value = getattr(model, name)
    if isinstance(value, bytes):  # char arrays (names, paths, text_data)
        return np.frombuffer(value, np.uint8)
    return np.ascontiguousarray(value).reshape(-1)


def _djb2(text: str, n: int) -> int:
    """MuJoCo's name hash (mj_hashString)."""
    h = 5381
    for c in text.encode():
        h = ((h * 33) ^ c) & 0xFFFFFFFFFFFFFFFF
    return h % n


def _buffer_bytes(arrays: dict) -> int:
    """mjModel's buffer size for these arrays: each starts 64-byte aligned."""
    offset = 0
    for name in ARRAY_NAMES:
        offset += -offset % 64 + arrays[name].nbytes
    return offset


class _Rule:
    """One array at capacity C: ``prefix`` then C blocks, each affine in C and slot j."""

    def __init__(self, two: np.ndarray, three: np.ndarray) -> None:
        self.dtype = two.dtype
        self.block = len(three) - len(two)
        self.fixed = len(two) - 2 * self.block
        wide = np.int64 if self.dtype.kind in "iub" else self.dtype
        p2, p3 = two[: self.fixed].astype(wide), three[: self.fixed].astype(wide)
        b20, b21 = (two[self.fixed + k * self.block : self.fixed + (k + 1) * self.block].astype(wide) for k in (0, 1))
        b30 = three[self.fixed : self.fixed + self.block].astype(wide)
        self.prefix, self.block0 = p2, b20
        if self.dtype.kind == "f":  # numbers must repeat exactly; no arithmetic on floats
            same = p2.tobytes() == p3.tobytes() and (self.block == 0 or b20.tobytes() == b21.tobytes() == b30.tobytes())
            self.affine = same
            self.prefix_step = self.per_capacity = self.per_slot = None
        else:
            self.affine = True
            self.prefix_step, self.per_capacity, self.per_slot = p3 - p2, b30 - b20, b21 - b20

    def at(self, capacity: int) -> np.ndarray:
        if self.dtype.kind == "f":
            return np.concatenate([self.prefix, np.tile(self.block0, capacity)]).astype(self.dtype)
        prefix = self.prefix + self.prefix_step * (capacity - 2)
        j = np.arange(capacity, dtype=np.int64)[:, None]
        blocks = self.block0 + self.per_capacity * (capacity - 2) + self.per_slot * j
        return np.concatenate([prefix, blocks.reshape(-1)]).astype(self.dtype)


class PoolWriter:
    """Writes the model of a pool of any capacity, learnt from compiled pools of 2 and 3.

    ``xml_of(capacity)`` is the pool's MJCF; ``parking(slots)`` the slots' (n, 3)
    positions in it; ``arena_bytes(capacity)`` its ``<size memory>``.
    """

    def __init__(
        self,
        xml_of: Callable[[int], str],
        parking: Callable[[np.ndarray], np.ndarray],
        arena_bytes: Callable[[int], int],
    ) -> None:
        self.parking, self.arena_bytes = parking, arena_bytes
        two, three = (mujoco.MjModel.from_xml_string(xml_of(k)) for k in (2, 3))
        self.sizes2 = np.array([int(getattr(two, n)) for n in SIZE_NAMES], np.int64)
        self.sizes3 = np.array([int(getattr(three, n)) for n in SIZE_NAMES], np.int64)
        self.rules = {name: _Rule(_array(two, name), _array(three, name)) for name in ARRAY_NAMES}
        blob = save(two)
        arrays = sum(_array(two, name).nbytes for name in ARRAY_NAMES)
        self.header = blob[:_HEADER_BYTES]
        self.structs = blob[_HEADER_BYTES + 8 * len(SIZE_NAMES) : len(blob) - arrays]  # opt, vis, stat, flags
        self._learn_slot(two)
        slack = {int(m.nbuffer) - _buffer_bytes({n: _array(m, n) for n in ARRAY_NAMES}) for m in (two, three)}
        self.buffer_slack = slack.pop()  # room mj_makeModel leaves to align the buffer itself
        self.valid = not slack
        self.valid &= all(rule.affine or name in _COMPUTED for name, rule in self.rules.items())
        if self.valid:
            compiled = mujoco.MjModel.from_xml_string(xml_of(CHECK_CAPACITY))
            try:
                self.valid = save(self.model(CHECK_CAPACITY)) == save(compiled)
            except ValueError:  # MuJoCo refused the written model
                self.valid = False

    def _learn_slot(self, two: mujoco.MjModel) -> None:
        """What one slot contributes to the sums and bounds the compiler takes over all slots."""
        data = mujoco.MjData(two)
        mujoco.mj_forward(two, data)
        slot_dofs = slice(int(two.body_dofadr[1]), int(two.body_dofadr[1] + two.body_dofnum[1]))
        diagonal = two.M_rowadr + two.M_rownnz - 1  # as setStat reads it
        self.slot_inertia = [float(data.M[a]) for a in diagonal[slot_dofs]]
        self.slot_mass = float(two.body_mass[1])
        self.slot_size = float(two.dof_length[slot_dofs.stop - 1])  # the body's length (rotational dof)
        self.slot_radius = float(two.geom_rbound[two.body_geomadr[1]])
        room = np.flatnonzero(two.geom_bodyid == 0)
        lo, hi = np.full(3, 1e10), np.full(3, -1e10)
        for g in room:  # as setStat: a plane's bound is a tenth of its size
            bound = float(two.geom_rbound[g])
            if bound <= 0 and two.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
                size = two.geom_size[g]
                bound = max(size[0], size[1]) * 0.1 if size[0] or size[1] else 0.01
            lo = np.minimum(lo, data.geom_xpos[g] - bound)
            hi = np.maximum(hi, data.geom_xpos[g] + bound)
        self.room_lo, self.room_hi = lo, hi
        self.names_per_object = int(two.nnames_map) // (two.nbody + two.njnt + two.ngeom)

    # ------------------------------------------------------------------ write
    def model(self, capacity: int) -> mujoco.MjModel:
        """The compiled model of ``capacity`` parked slots (capacity ≥ 2)."""
        if capacity < 2:
            raise ValueError("a written pool has at least 2 slots")
        sizes = self.sizes2 + (self.sizes3 - self.sizes2) * (capacity - 2)
        arrays = {name: rule.at(capacity) for name, rule in self.rules.items()}
        self._compute(arrays, capacity, dict(zip(SIZE_NAMES, sizes.tolist(), strict=True)))
        sizes[SIZE_NAMES.index("narena")] = self.arena_bytes(capacity)
        sizes[SIZE_NAMES.index("nbuffer")] = _buffer_bytes(arrays) + self.buffer_slack
        blob = b"".join([self.header, sizes.tobytes(), self.structs, *(arrays[n].tobytes() for n in ARRAY_NAMES)])
        model = mujoco.MjModel.from_binary_path("pool.mjb", {"pool.mjb": blob})
        self._statistics(model, capacity)
        return model

    def _compute(self, arrays: dict, capacity: int, n: dict) -> None:
        """The arrays that are not affine in the slot index."""
        park = self.parking(np.arange(capacity))
        arrays["body_pos"].reshape(-1, 3)[1:] = park
        for name in ("qpos0", "qpos_spring"):
            arrays[name].reshape(-1, 7)[:, :3] = park
        subtree = 0.0  # the world's subtree mass: the compiler's running sum over slots
        for _ in range(capacity):
            subtree += self.slot_mass
        arrays["body_subtreemass"][0] = subtree
        # The world's row of the body-dof pattern holds every dof; each slot's row its own.
        arrays["B_colind"] = np.concatenate([np.arange(n["nv"]), np.arange(n["nv"])]).astype(np.int32)
        # Only the world body has a name ("world"); empty names are not hashed.
        names_map = np.full(n["nnames_map"], -1, np.int32)
        names_map[_djb2("world", self.names_per_object * n["nbody"])] = 0
        arrays["names_map"] = names_map

    def _statistics(self, model: mujoco.MjModel, capacity: int) -> None:
        """mjStatistic as setStat computes it, in its order of summation."""
        nbody, nv = capacity + 1, model.nv
        meaninertia = meanmass = meansize = 0.0
        for _ in range(capacity):
            for value in self.slot_inertia:
                meaninertia += value
            meanmass += self.slot_mass
            meansize += self.slot_size / (nbody - 1)
        park = self.parking(np.arange(capacity))
        lo = np.minimum(self.room_lo, park.min(axis=0) - self.slot_radius)
        hi = np.maximum(self.room_hi, park.max(axis=0) + self.slot_radius)
        extent = max(1e-5, max(hi[0] - lo[0], max(hi[1] - lo[1], hi[2] - lo[2])))
        stat = model.stat
        stat.meaninertia = meaninertia / nv
        stat.meanmass = meanmass / (nbody - 1)
        stat.meansize = meansize
        stat.extent = max(extent, 2 * meansize)
        stat.center = (lo + hi) * 0.5
