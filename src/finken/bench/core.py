"""``finken bench core``: the simulator core against MuJoCo stepping alone.

For each N, N finkens hover on a grid at 2.4 m in a room grown to about 4 m² per
finken, with all sensors on: every control step runs the attitude loop and mixer,
the collision filter, the MuJoCo substeps and all five sensors of every finken
(``full_stack``). The same world is stepped by MuJoCo alone, in the same process and
interleaved (A, B, A, B, …), so the ratios are measured under the same load:

* ``mujoco_only`` — MuJoCo as it comes: constant hover forces, every finken in its
  collision detection, its profiling timers on; the baseline of the ratio;
* ``mujoco_as_finken_runs_it`` — MuJoCo's own part of the full stack: timers off
  and the collision flags the filter set (finken's settings, :mod:`finken.physics`).
  ``overhead_us`` is the full stack's time beyond it: the Python around MuJoCo.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from ..airframe import GRAVITY
from ..physics import mujoco_timers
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


#: Steps each workload of :func:`best_seconds_per_step` takes before it is timed.
WARM_UP = 5


def best_seconds_per_step(workloads: dict, steps: int, repeats: int) -> dict:
    """Best time per control step of each workload, measured interleaved.

    Each workload is a function that runs k control steps. Interleaving the repeats
    (A, B, A, B, …) exposes all of them to the same machine load.
    """
    for run_steps in workloads.values():
        run_steps(WARM_UP)  # compilation, caches
    best = dict.fromkeys(workloads, np.inf)
    for _ in range(repeats):
        for name, run_steps in workloads.items():
            start = time.perf_counter()
            run_steps(steps)
            best[name] = min(best[name], (time.perf_counter() - start) / steps)
    return best


def full_stack(sim: Simulation):
    """Control steps with every sensor read, as a behaviour would."""

    def run_steps(k: int) -> None:
        for _ in range(k):
            sim.step()
            sim.sense()

    return run_steps


def mujoco_only(sim: Simulation, as_finken_runs_it: bool = False):
    """The same world stepped by MuJoCo alone: constant hover forces, nothing else.

    As MuJoCo comes (its timers on, every finken in collision detection), or with the
    settings finken steps it with (timers off, the collision filter's flags as set
    for the world's first steps; the hovering grid keeps them right).
    """
    world = sim.world
    model, data, substeps = world.model, world.data, sim.substeps
    if as_finken_runs_it:
        sim.step(2)  # the filter sets the flags (the first step is taken with everyone in)
    world.qfrc[:] = 0.0
    world.qfrc[:, 2] = sim.airframe.mass * GRAVITY

    def run_steps(k: int) -> None:
        mujoco_timers(not as_finken_runs_it)
        try:
            for _ in range(k):
                mujoco.mj_step(model, data, substeps)
        finally:
            mujoco_timers(False)

    return run_steps


def rates(seconds_per_step: float, count: int, control_dt: float) -> dict:
    return {
        "real_time_factor": round(control_dt / seconds_per_step, 2),
        "finken_steps_per_s": round(count / seconds_per_step),
        "ms_per_control_step": round(seconds_per_step * 1e3, 4),
    }


def measure(count: int, steps: int, repeats: int = 3) -> dict:
    sim, bare_sim, settled_sim = hovering_simulation(count), hovering_simulation(count), hovering_simulation(count)
    workloads = {
        "full": full_stack(sim),
        "bare": mujoco_only(bare_sim),
        "settled": mujoco_only(settled_sim, as_finken_runs_it=True),
    }
    best = best_seconds_per_step(workloads, steps, repeats)
    return {
        "finkens": count,
        "room_size_m": list(sim.scene.room_size),
        "control_steps": steps,
        "full_stack": rates(best["full"], count, sim.control_dt),
        "mujoco_only": rates(best["bare"], count, sim.control_dt),
        "full_to_mujoco_ratio": round(best["full"] / best["bare"], 3),
        "mujoco_as_finken_runs_it": rates(best["settled"], count, sim.control_dt),
        "overhead_us": round((best["full"] - best["settled"]) * 1e6, 2),
        "colliding": sim.world.colliding,
    }


def steps_for(count: int, budget_s: float) -> int:
    """Enough control steps for about ``budget_s`` seconds of full-stack work."""
    probe = hovering_simulation(count)
    full_stack(probe)(2)
    start = time.perf_counter()
    full_stack(probe)(3)
    per_step = (time.perf_counter() - start) / 3
    return int(np.clip(budget_s / per_step, 10, 5000))


def run(counts=(4, 100, 1000), quick: bool = False) -> dict:
    budget = 0.3 if quick else 1.5
    repeats = 2 if quick else 3
    return {
        "benchmark": "core",
        "control_dt_s": 0.05,
        "physics_dt_s": 0.005,
        "mujoco": mujoco.__version__,
        "results": [measure(count, steps_for(count, budget), repeats) for count in counts],
    }
