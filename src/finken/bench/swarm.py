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
  see more neighbours, so sensing and contacts cost more as well;
* ``core on the flight`` — the core's full stack flying the flying swarm's recorded
  commands, no behaviour: the same trajectory, so MuJoCo does the flight's work (the
  hover is its cheapest case: at rest, exactly balanced, its step costs about two thirds
  of a moving finken's);
* ``flying swarm, episode`` — the same through the one episode loop
  (:meth:`finken.episode.Episode.step` with :class:`GridSwarm`, the swarm scenario on
  this grid): the behaviour, the acted state and readings, the contacts by the one
  rule and the scenario's metrics of every step (what ``finken run`` does, without
  writing files). ``episode_to_core`` is the target's ratio (≤ 2 at 4 finkens).
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from ..episode import Episode
from ..scenarios.swarm import SwarmScenario
from ..scene import Scene
from ..simulation import Simulation
from ..swarm.behaviour import SwarmBehaviour
from .core import WARM_UP, best_seconds_per_step, full_stack, grid_positions, hovering_simulation, rates, steps_for


class GridSwarm(SwarmScenario):
    """The swarm scene with its finkens on the core benchmark's grid (the placement rule has only 81 spots)."""

    def build(self, seed: int):
        count = self.parameters.finkens
        scene = Scene.for_finkens(count)
        controller = self.controller()
        sim = Simulation(scene, seed=seed, controller=controller)
        sim.add_finkens(grid_positions(scene, count))
        return sim, controller


def episode_steps(count: int, seed: int = 0):
    """Steps of the swarm scenario's episode on the grid, as ``full_stack`` runs them."""
    episode = Episode(GridSwarm(finkens=count), seed)

    def run_steps(k: int) -> None:
        for _ in range(k):
            episode.step()

    return run_steps


def _behaviour_then_hover(behaviour: SwarmBehaviour):
    def controller(sim) -> None:
        behaviour(sim)
        hover = np.zeros((sim.finken_count, 4))
        hover[:, 3] = sim.airframe.hover_throttle
        sim.set_command_rows(hover)

    return controller


def flown_commands(count: int, steps: int) -> np.ndarray:
    """The commands (steps, n, 4) the flying swarm gives in its first ``steps`` steps."""
    sim = hovering_simulation(count)
    sim.controller = SwarmBehaviour()
    flown = np.empty((steps, count, 4))
    for k in range(steps):
        sim.step()
        flown[k] = sim.commands
    return flown


def on_the_flight(count: int, steps: int, sim: Simulation | None = None):
    """The core's full stack flying recorded commands: each step sets them, steps, reads every sensor."""
    sim = sim if sim is not None else hovering_simulation(count)
    flown = flown_commands(count, steps)
    done = [0]

    def run_steps(k: int) -> None:
        for _ in range(k):
            sim.set_command_rows(flown[done[0]])
            done[0] += 1
            sim.step()
            sim.sense()

    return run_steps


def _stage_us(model, data, saved, function, before=(), calls: int = 5000) -> float:
    """Best of 3 of ``function``'s mean time (µs) from the saved state, after the stages ``before``."""
    kind = mujoco.mjtState.mjSTATE_INTEGRATION
    best = np.inf
    for _ in range(3):
        total = 0.0
        for _ in range(calls):
            mujoco.mj_setState(model, data, saved, kind)
            for earlier in before:
                earlier(model, data)
            start = time.perf_counter()
            function(model, data)
            total += time.perf_counter() - start
        best = min(best, total / calls)
    return round(best * 1e6, 3)


def mujoco_stages(count: int, steps: int = 300, calls: int = 5000) -> dict:
    """MuJoCo's step and two of its stages (µs per physics step) from a saved state: hovering, and in flight.

    The same model, no contacts and every finken out of collision detection in both: what
    differs is only the state MuJoCo computes on (the hover: at rest, exactly balanced).
    """
    hover = hovering_simulation(count)
    hover.step(steps)
    flight = hovering_simulation(count)
    on_the_flight(count, steps, flight)(steps)
    kind = mujoco.mjtState.mjSTATE_INTEGRATION
    out = {}
    for label, sim in (("hover", hover), ("flight", flight)):
        model, data = sim.world.model, sim.world.data
        saved = np.empty(mujoco.mj_stateSize(model, kind))
        mujoco.mj_getState(model, data, saved, kind)
        out[label] = {
            "mj_step": _stage_us(model, data, saved, mujoco.mj_step, calls=calls),
            "mj_fwdPosition": _stage_us(model, data, saved, mujoco.mj_fwdPosition, calls=calls),
            "mj_fwdVelocity": _stage_us(
                model, data, saved, mujoco.mj_fwdVelocity, before=(mujoco.mj_fwdPosition,), calls=calls
            ),
        }
    return out


def measure(count: int, steps: int, repeats: int) -> dict:
    core = hovering_simulation(count)
    computing = hovering_simulation(count)
    computing.controller = _behaviour_then_hover(SwarmBehaviour())
    flying = hovering_simulation(count)
    flying.controller = SwarmBehaviour()
    workloads = {
        "core": full_stack(core),
        "flight": on_the_flight(count, WARM_UP + repeats * steps),
        "computing": full_stack(computing),
        "flying": full_stack(flying),
        "episode": episode_steps(count),
    }
    best = best_seconds_per_step(workloads, steps, repeats)
    dt = core.control_dt
    return {
        "finkens": count,
        "control_steps": steps,
        "core_full_stack": rates(best["core"], count, dt),
        "core_plus_behaviour": rates(best["computing"], count, dt),
        "behaviour_overhead": round(best["computing"] / best["core"] - 1.0, 3),
        "flying_swarm": rates(best["flying"], count, dt),
        "flying_swarm_to_core": round(best["flying"] / best["core"], 3),
        "flying_swarm_episode": rates(best["episode"], count, dt),
        "episode_to_core": round(best["episode"] / best["core"], 3),
        "core_on_the_flight": rates(best["flight"], count, dt),
        "flight_to_hover": round(best["flight"] / best["core"], 3),
        "episode_to_core_on_the_flight": round(best["episode"] / best["flight"], 3),
    }


def run(counts=(4, 100, 1000), quick: bool = False) -> dict:
    budget = 0.3 if quick else 1.5
    repeats = 2 if quick else 3
    return {
        "benchmark": "swarm",
        "mujoco": mujoco.__version__,
        "results": [measure(count, steps_for(count, budget), repeats) for count in counts],
        # why the flight costs more than the hover: MuJoCo's own step on each state
        f"mujoco_us_per_physics_step_{counts[0]}_finkens": mujoco_stages(counts[0], calls=1000 if quick else 5000),
    }
