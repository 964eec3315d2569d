"""``finken bench recording``: what ``--record`` costs a run, and what its crash safety costs.

The swarm behaviour flies N finkens (on a grid, as in ``finken bench core``) for a
number of control steps; after each step the recorder takes its rows, as
``finken run --record`` does. The step and the recording are timed in the same loop,
so a busy machine slows both alike. Two recorders take turns on identical runs:

* ``parts``: the recorder as it is — complete part files every simulated second
  (readable after SIGKILL), merged into one file on close;
* ``groups``: the same recorder flushing only every 16 384 rows (no parts every
  second, close merges a few big parts): what flushing every second adds.

``record_share`` is (record + close) / step: the recording's cost relative to the
simulation it records.
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

from ..recording import Recorder
from ..scene import Scene
from ..simulation import Simulation
from ..swarm.behaviour import SwarmBehaviour
from ..swarm.config import SwarmConfig
from .core import grid_positions

MODES = {"parts": 1.0, "groups": math.inf}  # seconds between flushes


def _one(count: int, steps: int, flush_every: float, directory: Path) -> dict:
    scene = Scene.for_finkens(count)
    sim = Simulation(scene, seed=0, controller=SwarmBehaviour(SwarmConfig()))
    sim.add_finkens(grid_positions(scene, count))
    path = directory / f"run-{count}-{flush_every}.parquet"
    sim.sense()
    recorder = Recorder(path, sim, flush_every=flush_every, force=True)
    step_s = record_s = 0.0
    for _ in range(steps):
        start = time.perf_counter()
        sim.step()
        sim.sense()  # the episode senses every step anyway; the recorder reuses it
        middle = time.perf_counter()
        recorder.record(sim)
        record_s += time.perf_counter() - middle
        step_s += middle - start
    start = time.perf_counter()
    recorder.close()
    close_s = time.perf_counter() - start
    return {
        "step_ms": 1e3 * step_s / steps,
        "record_ms": 1e3 * record_s / steps,
        "close_s": close_s,
        "parts": recorder.parts,
        "bytes": path.stat().st_size,
        "rows": recorder.rows,
    }


def run(counts=(4, 100), quick: bool = False) -> dict:
    steps = 200 if quick else 1200
    rounds = 1 if quick else 3
    results: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="finken-bench-recording-") as name:
        directory = Path(name)
        for count in counts:
            best: dict[str, dict] = {}
            for _ in range(rounds):  # the modes take turns; the best round of each is kept
                for mode, every in MODES.items():
                    one = _one(count, steps, every, directory)
                    cost = one["record_ms"] * steps / 1e3 + one["close_s"]
                    one["record_share"] = cost / (one["step_ms"] * steps / 1e3)
                    if mode not in best or one["record_share"] < best[mode]["record_share"]:
                        best[mode] = one
            results[str(count)] = {
                mode: {key: round(value, 4) if isinstance(value, float) else value for key, value in one.items()}
                for mode, one in best.items()
            }
    return {"benchmark": "recording", "steps": steps, "control_dt": 0.05, "finkens": results}
