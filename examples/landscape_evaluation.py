"""Held-out evaluation of landscape searchers, shared by the landscape examples (no PyTorch needed).

A policy ``act(rows (n, 20)) -> actions (n, 4)`` of ``finken/LandscapeSearch-v0`` and the
spec's random walk (``finken bench landscape``'s ``spec`` strategy) on the same seeds,
scored as ``finken bench landscape`` scores them: the success rate (lightness ≥ 0.95
reached within the 120 s) and the median time to success.
"""

from __future__ import annotations

import statistics

import gymnasium as gym
import numpy as np

import finken.envs  # noqa: F401 - registers finken/LandscapeSearch-v0
from finken.envs.batch import BatchedWorlds
from finken.scenarios.landscape import simulate

ENV_ID = "finken/LandscapeSearch-v0"
EVAL_SEED = 10000
DURATION = 120.0


def batched_search(act, seeds: list[int], options: dict | None = None) -> list[dict]:
    """Held-out episodes of ``act(rows (n, 20)) -> actions (n, 4)``, all seeds at once: success and time.

    Flown as :class:`~finken.envs.batch.BatchedWorlds` (each world is ``gym.make(ENV_ID)``
    with that seed, bit for bit — tests/test_envs_vector.py); a world's first life only
    (a crash ends it). Success and time as the scenario's record counts them
    (``finken.landscape.search.Search``): the first reading ≥ 0.95 among the readings
    the searcher acted on, at (step + 1) · 50 ms.
    """
    options = options or gym.spec(ENV_ID).kwargs
    steps = int(options["max_steps"])
    batch = BatchedWorlds(
        "landscape", len(seeds), action_mode=options["action_mode"], height_range=options["height_range"]
    )
    rows = batch.reset(seeds=np.asarray(seeds))
    flying = np.ones(len(seeds), dtype=bool)
    crashed = np.zeros(len(seeds), dtype=bool)
    first = np.full(len(seeds), -1)
    for k in range(steps):
        found = flying & (first < 0) & (batch.lightness >= 0.95)
        first[found] = k
        rows, _, terminated, truncated, _ = batch.step(act(rows))
        crashed |= flying & terminated  # without stop_at_success a life ends early only by a crash
        flying &= ~(terminated | truncated)
    return [
        {"success": bool(k >= 0), "time": round((k + 1) * 0.05, 3) if k >= 0 else None, "crashed": bool(c)}
        for k, c in zip(first, crashed, strict=True)
    ]


def statistics_of(runs: list[dict]) -> dict:
    """Success rate and median time to success (and crashes, where counted) of some runs."""
    times = [r["time"] for r in runs if r["success"]]
    out = {
        "runs": len(runs),
        "successes": len(times),
        "success_rate": round(len(times) / len(runs), 4),
        "median_time_to_success_s": round(statistics.median(times), 3) if times else None,
    }
    if any("crashed" in r for r in runs):
        out["crashed_before_the_end"] = sum(bool(r.get("crashed")) for r in runs)
    return out


def spec_walk(seeds: list[int]) -> list[dict]:
    """The spec's random walk (``finken bench landscape``'s ``spec`` strategy) on the same seeds."""
    texture = gym.make(ENV_ID).unwrapped.multi.scenario.texture
    runs = []
    for seed in seeds:
        search = simulate(texture, "spec", seed, DURATION)
        runs.append({"success": search.success, "time": search.time_to_success})
    return runs
