"""The simulation as the scripts see it during one phase of one pass, computed on arrays.

A :class:`Snapshot` is taken before each phase (actuation, sensing): the state of
every finken, its rotation matrix, its parts' frames, the proximity readings with
their detected points, and the floor camera's lightness — the readings the scene's
sensor models report (:mod:`finken.sensors.pipeline`; exact for the ideal sensors),
the same numbers the Python behaviours read. Each is computed for all
finkens at once, the first time a script asks for it in the phase; a script's call
then indexes a row. Rotations come from the simulation's quaternions with the same
expressions as its pitch, roll and yaw (:func:`finken.frames.rotation_from_quat`),
and the parts' fixed frames are signed permutations, so a part's matrix entries are
the body's entries exactly.
"""

from __future__ import annotations

import numpy as np

from ..floor import FloorTexture
from ..frames import SENSOR_AXES_BODY, rotation_from_quat
from ..sensors.colour import ColourSensor, camera_positions
from ..sensors.proximity import HIT_FINKEN
from ..simulation import rows_by_id
from .detection import detected_points
from .objects import FINKEN_PARTS

__all__ = ["Snapshot"]


class Snapshot:
    """One phase's view of ``sim`` (see the module docs); ``time`` is the pass's simulated time."""

    def __init__(self, sim, time: float, texture: FloorTexture | None = None) -> None:
        self.sim = sim
        self.time = float(time)
        self._texture = texture
        self._state = None
        self._rows: dict[int, int] | None = None
        self._rotations: np.ndarray | None = None
        self._parts: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._angular: np.ndarray | None = None
        self._points: tuple[np.ndarray, np.ndarray] | None = None
        self._lightness: np.ndarray | None = None
        #: What the API derives from this phase's arrays, once (e.g. every sensor's V-REP tuple).
        self.cache: dict[str, object] = {}

    @property
    def state(self):
        if self._state is None:
            self._state = self.sim.state
        return self._state

    @property
    def ids(self) -> np.ndarray:
        return self.state.ids

    @property
    def rows(self) -> dict[int, int]:
        if self._rows is None:
            ids = self.state.ids
            self._rows = dict(zip(ids.tolist(), range(len(ids)), strict=True))
        return self._rows

    @property
    def rotations(self) -> np.ndarray:
        """(n, 3, 3) body → world."""
        if self._rotations is None:
            self._rotations = rotation_from_quat(self.state.quaternions)
        return self._rotations

    def row(self, finken: int) -> int:
        return self.rows[finken]

    def part(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (n, 3, 3) and positions (n, 3) of part ``index`` of every finken."""
        if index not in self._parts:
            part = FINKEN_PARTS[index]
            rotations = self.rotations @ part.rotation
            positions = self.state.positions + self.rotations @ np.asarray(part.offset, dtype=np.float64)
            self._parts[index] = (rotations, positions)
        return self._parts[index]

    @property
    def angular_velocities(self) -> np.ndarray:
        """(n, 3) world frame (the simulation keeps them in the body frame)."""
        if self._angular is None:
            self._angular = np.einsum("nij,nj->ni", self.rotations, self.state.angular_velocities)
        return self._angular

    @property
    def readings(self):
        return self.sim.sense()

    def detections(self) -> tuple[np.ndarray, np.ndarray]:
        """Detected points and surface normals (n, 5, 3), world frame; NaN where nothing is detected."""
        if self._points is None:
            readings, sim = self.readings, self.sim
            radius = sim.airframe.collision_radius
            axes = np.einsum("nij,kj->nki", self.rotations, SENSOR_AXES_BODY)
            kind = readings.kind
            centres = np.zeros(kind.shape + (3,))
            finken = kind == HIT_FINKEN
            if finken.any():
                rows, here = rows_by_id(self.state.ids, readings.hit_id[finken])
                # a modelled reading's ping may have measured a finken that has left since: straight ahead
                ahead = self.state.positions[:, None, :] + axes * (readings.distances + radius)[..., None]
                centres[finken] = np.where(here[:, None], self.state.positions[rows], ahead[finken])
            sensors = sim.sensors
            self._points = detected_points(
                self.state.positions, axes, readings.distances, kind, np.maximum(readings.hit_id, 0), centres,
                sensors.walls_lo, sensors.walls_hi, sensors.cos_half, radius,
            )  # fmt: skip
        return self._points

    def lightness(self) -> np.ndarray:
        """(n,) what each finken's floor camera reads (0 black … 1 white), through the scene's colour model."""
        if self._lightness is None:
            self._lightness = ColourSensor(self._texture).read(self.sim)
        return self._lightness

    def camera_positions(self) -> np.ndarray:
        """(n, 3) where the floor cameras are."""
        return camera_positions(self.state.positions, self.state.quaternions)
