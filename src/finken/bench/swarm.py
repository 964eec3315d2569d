"""``finken bench swarm``: what the spec's behaviour adds to the core's full stack.

Three workloads start from the core benchmark's world (N finkens on a grid at 2.4 m,
room grown to about 4 m² per finken), read every sensor each control step and are
timed interleaved in one run:

* ``core`` — ``finken bench core``'s full stack: hovering at fixed commands;
* ``core + behaviour`` — the same hovering world, with the vectorized
  :class:`~finken.swarm.behaviour.SwarmBehaviour` computing every finken's commands
  each step (state, errors, PIDs, commands) and the hover commands then put back,
  so the world stays the core's: the difference is the behaviour's own cost;
* ``flying swarm`` — the behaviour in charge: the finkens move, come closer and
  see more neighbours, so sensing and contacts cost more as well (for information).
"""

from __future__ import annotations

import mujoco

from ..swarm.behaviour import SwarmBehaviour
from .core import best_seconds_per_step, full_stack, hovering_simulation, rates, steps_for


def _behaviour_then_hover(behaviour: SwarmBehaviour):
    def controller(sim) -> None:
        behaviour(sim)
        sim.set_commands(pitch=0.0, roll=0.0, yaw=0.0, throttle=sim.airframe.hover_throttle)

    return controller


def measure(count: int, steps: int, repeats: int) -> dict:
    core = hovering_simulation(count)
    computing = hovering_simulation(count)
    computing.controller = _behaviour_then_hover(SwarmBehaviour())
    flying = hovering_simulation(count)
    flying.controller = SwarmBehaviour()
    best = best_seconds_per_step(
        {"core": full_stack(core), "computing": full_stack(computing), "flying": full_stack(flying)},
        steps,
        repeats,
    )
    dt = core.control_dt
    return {
        "finkens": count,
        "control_steps": steps,
        "core_full_stack": rates(best["core"], count, dt),
        "core_plus_behaviour": rates(best["computing"], count, dt),
        "behaviour_overhead": round(best["computing"] / best["core"] - 1.0, 3),
        "flying_swarm": rates(best["flying"], count, dt),
        "flying_swarm_to_core": round(best["flying"] / best["core"], 3),
    }


def run(counts=(4, 100, 1000), quick: bool = False) -> dict:
    budget = 0.3 if quick else 1.5
    repeats = 2 if quick else 3
    return {
        "benchmark": "swarm",
        "mujoco": mujoco.__version__,
        "results": [measure(count, steps_for(count, budget), repeats) for count in counts],
    }
