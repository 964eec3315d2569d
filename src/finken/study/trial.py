"""One trial: a scenario with one set of parameters, run over several seeds in one process.

This is what a Ray task runs (:mod:`finken.study.engine`), and it knows nothing of
Ray: the seeds of a trial are batched into one call so that the engine's cost is paid
once per trial, not once per episode. It loads the scenario by its reference string
(:func:`finken.scenarios.load`), so a user's scenario file works in the workers too
(at the same path on every node of a cluster).
"""

from __future__ import annotations

import math
import numbers
import os
import time
import warnings
from typing import Any

from .. import parameters as params
from .. import scenarios
from ..episode import run_episode

__all__ = ["numeric_summary", "run_seeds"]


def numeric_summary(summary: dict[str, Any], names: tuple[str, ...] | None = None) -> dict[str, float]:
    """The numbers of a scenario's summary (bool → 0/1, None → NaN), optionally only ``names``."""
    out = {}
    for key, value in summary.items():
        if names is not None and key not in names:
            continue
        if value is None:
            out[key] = math.nan
        elif isinstance(value, numbers.Real):
            out[key] = float(value)
    return out


def run_seeds(reference: str, tree: dict[str, Any], seeds: list[int], duration: float) -> dict[str, Any]:
    """Run ``reference``'s scenario with parameters ``tree`` (dotted keys) for each seed.

    Returns the per-seed numbers of the summary, the simulation's wall time per seed,
    the process id and the warnings the parameters raised (e.g. weights not summing to 1).
    """
    cls = scenarios.load(reference)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scenario = cls(params.build(cls.Parameters, tree))
    per_seed, walls, shares = [], [], set()
    for seed in seeds:
        start = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            episode = run_episode(scenario, int(seed), duration=duration)
        walls.append(time.perf_counter() - start)
        summary = episode.summary()
        shares |= {key for key, value in summary.items() if isinstance(value, bool)}
        per_seed.append(numeric_summary(summary))
    return {
        "seeds": [int(s) for s in seeds],
        "metrics": per_seed,
        "shares": sorted(shares),  # yes/no metrics: their mean is a share of seeds
        "episode_wall_s": walls,
        "pid": os.getpid(),
        "warnings": sorted({str(w.message) for w in caught}),
    }
