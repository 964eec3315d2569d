"""When a finken's life ends: the one crash rule of the learning environments.

A finken has crashed when it

* touches anything — a wall, the floor, another finken (MuJoCo's contacts, as the one
  contact rule of :mod:`finken.metrics` counts them);
* is outside its room: beyond the walls' inner faces, below the floor or above the
  ``ceiling`` (default 4 m; the walls are 2.4 m high);
* has lost control: tilted more than :data:`MAX_TILT` degrees (pitch or roll) or
  spinning faster than :data:`MAX_SPIN` rad/s — a real finken would tumble and fall,
  and the simulation of a tumbling body at full thrust gets unstable;
* has a state that is not finite.
"""

from __future__ import annotations

import numpy as np

__all__ = ["DEFAULT_CEILING", "MAX_SPIN", "MAX_TILT", "crashed"]

DEFAULT_CEILING = 4.0
MAX_TILT = 60.0
MAX_SPIN = 30.0


def crashed(
    touching: np.ndarray,
    local_positions: np.ndarray,
    inner_half_extent: np.ndarray,
    ceiling: float,
    pitch_deg: np.ndarray,
    roll_deg: np.ndarray,
    angular_velocities: np.ndarray,
) -> np.ndarray:
    """(n,) bool by the rule of the module docs; positions are in the finken's own room."""
    p = local_positions
    outside = np.any(np.abs(p[:, :2]) >= inner_half_extent, axis=1) | (p[:, 2] > ceiling) | (p[:, 2] < 0.0)
    tilted = (np.abs(pitch_deg) > MAX_TILT) | (np.abs(roll_deg) > MAX_TILT)
    spinning = np.einsum("ij,ij->i", angular_velocities, angular_velocities) > MAX_SPIN**2
    finite = np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(angular_velocities), axis=1)
    return touching | outside | tilted | spinning | ~finite
