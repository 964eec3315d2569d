"""A tiny scenario for the study tests: a known loss of its parameters, and ways to fail or be slow.

The loss is (x − 0.3)² + (y − 2)²/10 plus a small seed-dependent term, so a study
over x and y has a known best; ``fail_above`` makes an episode raise, ``sleep`` keeps
it busy (for the tests that kill a worker or a driver mid-trial) and ``log`` appends
one line per episode (to count executions).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass

from finken.parameters import Parameters, leaf
from finken.scenario import Scenario
from finken.scene import Scene
from finken.simulation import Simulation


@dataclass(frozen=True)
class ToyParameters(Parameters):
    what = "toy parameters"

    x: float = leaf(0.0, "the first parameter", minimum=-10, maximum=10)
    y: int = leaf(0, "an integer parameter", minimum=-10, maximum=10)
    mode: str = leaf("a", "a choice", choices=("a", "b", "c"))
    fail_above: float = leaf(100.0, "episodes with x above this raise")
    sleep: float = leaf(0.0, "wall seconds each episode sleeps", minimum=0)
    log: str = leaf("", "append one JSON line per episode to this file")


class ToyScenario(Scenario):
    name = "toy"
    Parameters = ToyParameters
    duration = 0.1

    def build(self, seed: int):
        sim = Simulation(Scene(), seed=seed)
        sim.add_finken((0.0, 0.0, 1.0))
        return sim, None

    def begin(self, episode) -> None:
        p = self.parameters
        if p.log:
            with open(p.log, "a") as file:
                file.write(json.dumps({"x": p.x, "y": p.y, "seed": episode.seed, "pid": os.getpid()}) + "\n")
        if p.x > p.fail_above:
            raise RuntimeError(f"x = {p.x:.3f} is above {p.fail_above}")
        if p.sleep:
            time.sleep(p.sleep)

    def summary(self, episode) -> dict:
        p = self.parameters
        bonus = {"a": 0.0, "b": 0.5, "c": 1.0}[p.mode]
        return {
            "loss": (p.x - 0.3) ** 2 + (p.y - 2) ** 2 / 10 + bonus + 0.001 * (episode.seed % 3),
            "x_seen": p.x,
            "collisions": 0,
            "flag": episode.seed % 2 == 0,
            "label": "not a number",
        }
