"""``finken bench swarm``: what the spec's behaviour adds to the core's full stack.

Both workloads start from the core benchmark's world (N finkens on a grid at 2.4 m,
room grown to about 4 m² per finken) and read every sensor each control step; one
hovers at fixed commands (``finken bench core``'s full stack), the other runs the
vectorized :class:`~finken.swarm.behaviour.SwarmBehaviour` as its controller.
They are timed interleaved in one run.
"""

from __future__ import annotations

import mujoco

from ..swarm.behaviour import SwarmBehaviour
from .core import best_seconds_per_step, full_stack, hovering_simulation, rates, steps_for


def measure(count: int, steps: int, repeats: int) -> dict:
    core = hovering_simulation(count)
    swarm = hovering_simulation(count)
    swarm.controller = SwarmBehaviour()
    best = best_seconds_per_step({"core": full_stack(core), "swarm": full_stack(swarm)}, steps, repeats)
    return {
        "finkens": count,
        "control_steps": steps,
        "core_full_stack": rates(best["core"], count, core.control_dt),
        "with_swarm_behaviour": rates(best["swarm"], count, swarm.control_dt),
        "behaviour_overhead": round(best["swarm"] / best["core"] - 1.0, 3),
    }


def run(counts=(4, 100, 1000), quick: bool = False) -> dict:
    budget = 0.3 if quick else 1.5
    repeats = 2 if quick else 3
    return {
        "benchmark": "swarm",
        "mujoco": mujoco.__version__,
        "results": [measure(count, steps_for(count, budget), repeats) for count in counts],
    }
