"""Floor colour sensors: the report's 1-pixel downward camera, and a 3 × 3 variant.

The report's sensor is a vision sensor of 1 pixel looking straight down. A small
shape on top of the finken serves only as a reference point; every step the scene
script moves the camera to that point's x, y and sets its height to 0.03 m above the
floor, and never rotates it (it lives outside the finken's object hierarchy). Here:

* the *top reference point* is ``TOP_REFERENCE_OFFSET`` (0.03 m) above the finken's
  origin along the body's up axis — so when the finken tilts by θ the point, and the
  camera under it, moves sideways by 0.03·sin θ (≤ 5 mm at the 10° limit);
* the camera is at that point's (x, y), ``CAMERA_HEIGHT`` (0.03 m) above the floor,
  looking straight down (world −z), not tilted with the finken; at 3 cm a 1-pixel
  camera sees the texture at that one spot, so the reading is
  :meth:`FloorTexture.lightness_at` there (bilinear);
* the reading is lightness in [0, 1] (0 black, 1 white). The behaviours use the
  report's *gradient value* 1 − lightness (black 1, white 0 = the goal);
* :meth:`ColourSensor.read` gives what the scene's colour model reports (noise and
  quantization, :class:`~finken.sensors.models.ColourModel`; exact by default),
  :meth:`ColourSensor.read_state` the exact lightness (the ground truth the
  scenario's metrics use).

:class:`PatchSensor` is the report's proposed improvement: a 3 × 3-pixel camera at
the same place whose pixels are ``spacing`` metres apart on the floor, aligned with
the world axes (the camera does not rotate). ``patch[i, j]`` is the lightness at
``(x + (j − 1)·s, y + (1 − i)·s)`` — row 0 is the +y side, as in a picture seen from
above — and :func:`gradient_from_patch` turns it into the lightness gradient
(∂L/∂x, ∂L/∂y) in the world frame (Prewitt: the mean of the three central
differences along each axis, divided by 2s).
"""

from __future__ import annotations

import numpy as np

from ..floor import FloorTexture
from ..frames import body_up_from_quat
from .pipeline import colour_reading

#: The reference shape on top of the finken: this far above its origin, body up axis.
TOP_REFERENCE_OFFSET = 0.03
#: The camera's height above the floor (the report's scene script: pos[3] = 0.03).
CAMERA_HEIGHT = 0.03
#: Default distance between the 3 × 3 camera's pixels on the floor (metres).
DEFAULT_SPACING = 0.1

#: Offsets of the 3 × 3 pixels in units of the spacing, (3, 3, 2): (dx, dy).
_PATCH_OFFSETS = np.stack(np.meshgrid(np.array([-1.0, 0.0, 1.0]), np.array([1.0, 0.0, -1.0])), axis=-1)


def reference_points(
    positions: np.ndarray, quaternions: np.ndarray, offset: float = TOP_REFERENCE_OFFSET
) -> np.ndarray:
    """World positions (n, 3) of the top reference points: origin + offset·(body up)."""
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    up = body_up_from_quat(np.asarray(quaternions, dtype=np.float64).reshape(-1, 4))
    return positions + offset * up


def camera_positions(
    positions: np.ndarray, quaternions: np.ndarray, offset: float = TOP_REFERENCE_OFFSET
) -> np.ndarray:
    """Where the cameras are (n, 3): under the reference points, at ``CAMERA_HEIGHT``."""
    points = reference_points(positions, quaternions, offset)
    points[:, 2] = CAMERA_HEIGHT
    return points


def read_patch(texture: FloorTexture, xy: np.ndarray, spacing: float = DEFAULT_SPACING) -> np.ndarray:
    """The 3 × 3 lightness patches (n, 3, 3) around floor points ``xy`` (n, 2)."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    points = xy[:, None, None, :] + spacing * _PATCH_OFFSETS[None]
    return texture.lightness_at(points)


def gradient_from_patch(patch: np.ndarray, spacing: float = DEFAULT_SPACING) -> np.ndarray:
    """World lightness gradients (n, 2) = (∂L/∂x, ∂L/∂y) from patches (n, 3, 3) (per metre)."""
    patch = np.asarray(patch, dtype=np.float64)
    gx = np.mean(patch[..., :, 2] - patch[..., :, 0], axis=-1) / (2 * spacing)
    gy = np.mean(patch[..., 0, :] - patch[..., 2, :], axis=-1) / (2 * spacing)
    return np.stack([gx, gy], axis=-1)


class ColourSensor:
    """The report's 1-pixel floor camera for every finken of a simulation."""

    def __init__(self, texture: FloorTexture, offset: float = TOP_REFERENCE_OFFSET) -> None:
        self.texture = texture
        self.offset = float(offset)

    def points(self, sim) -> np.ndarray:
        """Floor points (n, 2) the cameras look at, one row per finken (``sim.ids`` order)."""
        return self.points_of(sim.state)

    def points_of(self, state) -> np.ndarray:
        """Floor points (n, 2) the cameras look at for a :class:`~finken.simulation.State`."""
        return camera_positions(state.positions, state.quaternions, self.offset)[:, :2]

    def read(self, sim) -> np.ndarray:
        """Lightness (n,) in [0, 1] under every finken, as the scene's colour model reports it."""
        return self._modelled(sim, self.read_state(sim.state))

    @staticmethod
    def _modelled(sim, lightness: np.ndarray) -> np.ndarray:
        """The scene's :class:`~finken.sensors.models.ColourModel` applied (exact for the ideal one)."""
        return colour_reading(sim.scene.sensors.colour, lightness, sim.ids, sim.steps, sim.noise_key)

    def read_state(self, state) -> np.ndarray:
        """Lightness (n,) under every finken of a :class:`~finken.simulation.State`."""
        return self.texture.lightness_at(self.points_of(state))

    def gradient_value(self, sim) -> np.ndarray:
        """The report's value: 1 − lightness (0 is the goal)."""
        return 1.0 - self.read(sim)


class PatchSensor(ColourSensor):
    """A 3 × 3-pixel floor camera at the same place, pixels ``spacing`` metres apart."""

    def __init__(
        self, texture: FloorTexture, spacing: float = DEFAULT_SPACING, offset: float = TOP_REFERENCE_OFFSET
    ) -> None:
        super().__init__(texture, offset)
        if not (np.isfinite(spacing) and spacing > 0):
            raise ValueError(f"pixel spacing {spacing!r} must be a positive number of metres")
        self.spacing = float(spacing)

    def read_patch(self, sim) -> np.ndarray:
        """(n, 3, 3) lightness patches as the scene's colour model reports them; the centre is the 1-pixel reading."""
        return self._modelled(sim, read_patch(self.texture, self.points(sim), self.spacing))

    def gradient(self, sim) -> tuple[np.ndarray, np.ndarray]:
        """(centre lightness (n,), world gradient (n, 2)) from one patch reading."""
        patch = self.read_patch(sim)
        return patch[:, 1, 1], gradient_from_patch(patch, self.spacing)
