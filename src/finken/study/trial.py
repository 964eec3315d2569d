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

import numpy as np
from scipy import stats

from .. import parameters as params
from .. import scenarios
from ..episode import run_episode

__all__ = ["mean_ci", "numeric_summary", "run_seeds"]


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
    per_seed, walls = [], []
    for seed in seeds:
        start = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            episode = run_episode(scenario, int(seed), duration=duration)
        walls.append(time.perf_counter() - start)
        per_seed.append(numeric_summary(episode.summary()))
    return {
        "seeds": [int(s) for s in seeds],
        "metrics": per_seed,
        "episode_wall_s": walls,
        "pid": os.getpid(),
        "warnings": sorted({str(w.message) for w in caught}),
    }


def mean_ci(values: Any, level: float = 0.95) -> tuple[float, float, float, int]:
    """(mean, low, high of the ``level`` confidence interval, count), NaNs left out.

    A 0/1 metric (a share of seeds, e.g. ``aggregated_end``) gets Wilson's score
    interval, which stays inside [0, 1] and is not empty when every seed agrees; any
    other metric Student's t interval. One value has no interval (NaN bounds).
    """
    x = np.asarray(values, dtype=float)
    x = x[~np.isnan(x)]
    n = len(x)
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    mean = float(x.mean())
    z = float(stats.norm.ppf(0.5 + level / 2))
    if np.all((x == 0) | (x == 1)):
        centre = (mean + z * z / (2 * n)) / (1 + z * z / n)
        half = z / (1 + z * z / n) * math.sqrt(mean * (1 - mean) / n + z * z / (4 * n * n))
        return mean, max(0.0, centre - half), min(1.0, centre + half), n
    if n == 1:
        return mean, math.nan, math.nan, 1
    half = float(stats.t.ppf(0.5 + level / 2, n - 1)) * float(x.std(ddof=1)) / math.sqrt(n)
    return mean, mean - half, mean + half, n
