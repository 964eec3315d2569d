"""``finken bench vrep``: what running the spec's behaviour as a V-REP Lua child script costs.

For each N, two copies of the core benchmark's world (N finkens on a grid at 2.4 m,
room grown to about 4 m² per finken) fly the spec's swarm behaviour, timed
interleaved in one run: one with the vectorized Python
:class:`~finken.swarm.behaviour.SwarmBehaviour`, one with finken's own
``swarm_child.lua`` on every finken through the V-REP layer (one Lua state per
finken, every call of the protocol, ``sensors_at_start`` so both fly the same). The
two fly the same trajectory bit for bit (``same_trajectory``); the difference is the
layer's cost, per finken and control step. Each workload is timed by the wall clock
and by the process's CPU time (the best of the repeats, each): on a machine shared
with other jobs the wall clock also counts the time others had the CPU, the CPU time
does not.
"""

from __future__ import annotations

import time

import lupa
import mujoco
import numpy as np

from ..scene import Scene
from ..simulation import Simulation
from ..swarm.behaviour import SwarmBehaviour
from ..vrep import SCRIPTS, VrepController
from .core import grid_positions, rates


def _world(count: int, controller) -> Simulation:
    scene = Scene.for_finkens(count)
    sim = Simulation(scene, seed=0, controller=controller)
    sim.add_finkens(grid_positions(scene, count))
    return sim


def _steps(sim: Simulation, controller=None):
    def run_steps(k: int) -> None:
        for _ in range(k):
            sim.step()
            if controller is not None:
                controller.sense(sim)

    return run_steps


def _best(workloads: dict, steps: int, repeats: int) -> dict:
    """Best wall and CPU seconds per control step of each workload, repeats interleaved."""
    for run_steps in workloads.values():
        run_steps(5)  # warm up (compiled kernels, module loading)
    best = {name: [np.inf, np.inf] for name in workloads}
    for _ in range(repeats):
        for name, run_steps in workloads.items():
            wall, cpu = time.perf_counter(), time.process_time()
            run_steps(steps)
            best[name][0] = min(best[name][0], (time.perf_counter() - wall) / steps)
            best[name][1] = min(best[name][1], (time.process_time() - cpu) / steps)
    return best


def measure(count: int, steps: int, repeats: int) -> dict:
    python = _world(count, SwarmBehaviour())
    controller = VrepController(script=SCRIPTS / "swarm_child.lua", sensors_at_start=True)
    lua = _world(count, controller)
    best = _best({"python": _steps(python), "lua": _steps(lua, controller)}, steps, repeats)
    dt = python.control_dt
    (py_wall, py_cpu), (lua_wall, lua_cpu) = best["python"], best["lua"]
    return {
        "finkens": count,
        "control_steps": steps,
        "python_swarm_behaviour": rates(py_wall, count, dt),
        "lua_child_scripts": rates(lua_wall, count, dt),
        "lua_to_python": round(lua_wall / py_wall, 2),
        "layer_us_per_finken_step": round((lua_wall - py_wall) / count * 1e6, 1),
        "cpu": {
            "python_real_time_factor": round(dt / py_cpu, 2),
            "lua_real_time_factor": round(dt / lua_cpu, 2),
            "lua_to_python": round(lua_cpu / py_cpu, 2),
            "layer_us_per_finken_step": round((lua_cpu - py_cpu) / count * 1e6, 1),
        },
        "same_trajectory": bool(np.array_equal(python.state.positions, lua.state.positions)),
    }


def run(counts=(4, 16, 64, 256), quick: bool = False) -> dict:
    repeats = 2 if quick else 3
    results = []
    for count in counts:
        steps = int(np.clip((40 if quick else 200) * 16 / max(count, 1), 8, 400))
        results.append(measure(count, steps, repeats))
    return {"benchmark": "vrep", "lua": "Lua 5.1 (lupa.lua51)", "lupa": lupa.__version__, "mujoco": mujoco.__version__,
            "results": results}  # fmt: skip
