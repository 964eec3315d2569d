"""``finken bench core``: the simulator core against MuJoCo stepping alone.

For each N, N finkens hover on a grid at 2.4 m in a room grown to about 4 m² per
finken, with all sensors on: every control step runs the attitude loop and mixer,
the MuJoCo substeps and all five sensors of every finken. The same world is then
stepped by MuJoCo alone (no sensors, no attitude loop, constant hover forces), in
the same process, so the ratio of the two is measured under the same conditions.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from ..airframe import GRAVITY
from ..scene import Scene
from ..simulation import Simulation

FLIGHT_HEIGHT = 2.4


def grid_positions(scene: Scene, count: int, height: float = FLIGHT_HEIGHT) -> np.ndarray:
    """``count`` positions on a square grid filling the room, at ``height``."""
    side = int(np.ceil(np.sqrt(count)))
    extent = scene.inner_half_extent - 0.5
    xs = np.linspace(-extent[0], extent[0], side) if side > 1 else np.zeros(1)
    ys = np.linspace(-extent[1], extent[1], side) if side > 1 else np.zeros(1)
    grid = np.array(np.meshgrid(xs, ys)).reshape(2, -1).T[:count]
    return np.column_stack([grid, np.full(count, height)])


def hovering_simulation(count: int, seed: int = 0) -> Simulation:
    scene = Scene.for_finkens(count)
    sim = Simulation(scene, seed=seed)
    sim.add_finkens(grid_positions(scene, count))
    sim.set_commands(throttle=sim.airframe.hover_throttle)
    return sim


def _best_seconds_per_step(run_steps, steps: int, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        run_steps(steps)
        best = min(best, (time.perf_counter() - start) / steps)
    return best


def measure(count: int, steps: int, repeats: int = 3) -> dict:
    sim = hovering_simulation(count)

    def full_stack(k: int) -> None:
        for _ in range(k):
            sim.step()
            sim.sense()

    full_stack(5)  # warm up
    full = _best_seconds_per_step(full_stack, steps, repeats)

    world = sim.world
    model, data = world.model, world.data
    world.qfrc[:] = 0.0
    world.qfrc[:, 2] = sim.airframe.mass * GRAVITY  # hover force on every body, fixed
    substeps = sim.substeps

    def mujoco_only(k: int) -> None:
        for _ in range(k):
            mujoco.mj_step(model, data, nstep=substeps)

    mujoco_only(5)
    bare = _best_seconds_per_step(mujoco_only, steps, repeats)
    dt = sim.control_dt
    return {
        "finkens": count,
        "room_size_m": list(sim.scene.room_size),
        "control_steps": steps,
        "full_stack": {
            "real_time_factor": round(dt / full, 2),
            "finken_steps_per_s": round(count / full),
            "ms_per_control_step": round(full * 1e3, 4),
        },
        "mujoco_only": {
            "real_time_factor": round(dt / bare, 2),
            "finken_steps_per_s": round(count / bare),
            "ms_per_control_step": round(bare * 1e3, 4),
        },
        "full_to_mujoco_ratio": round(full / bare, 3),
    }


def run(counts=(4, 100, 1000), quick: bool = False) -> dict:
    budget = 0.3 if quick else 1.5  # seconds of full-stack work per measurement, roughly
    results = []
    for count in counts:
        probe = hovering_simulation(count)
        start = time.perf_counter()
        for _ in range(3):
            probe.step()
            probe.sense()
        per_step = (time.perf_counter() - start) / 3
        steps = int(np.clip(budget / per_step, 10, 5000))
        results.append(measure(count, steps, repeats=2 if quick else 3))
    return {
        "benchmark": "core",
        "control_dt_s": 0.05,
        "physics_dt_s": 0.005,
        "mujoco": mujoco.__version__,
        "results": results,
    }
