"""Means and 95 % confidence intervals of a trial's per-seed numbers."""

from __future__ import annotations

import math
from functools import cache
from typing import Any

import numpy as np
from scipy import stats

__all__ = ["mean_ci"]


def mean_ci(values: Any, level: float = 0.95, share: bool = False) -> tuple[float, float, float, int]:
    """(mean, low, high of the ``level`` confidence interval, count), NaNs left out.

    A yes/no metric (``share``: its mean is a share of seeds, e.g. ``aggregated_end``)
    gets Wilson's score interval, which stays inside [0, 1] and is not empty when every
    seed agrees; any other metric Student's t interval. One value has no interval.
    """
    x = np.asarray(values, dtype=float)
    x = x[~np.isnan(x)]
    n = len(x)
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    mean = float(x.mean())
    z = _normal_quantile(0.5 + level / 2)
    if share and np.all((x == 0) | (x == 1)):
        centre = (mean + z * z / (2 * n)) / (1 + z * z / n)
        half = z / (1 + z * z / n) * math.sqrt(mean * (1 - mean) / n + z * z / (4 * n * n))
        return mean, max(0.0, centre - half), min(1.0, centre + half), n
    if n == 1:
        return mean, math.nan, math.nan, 1
    half = _t_quantile(0.5 + level / 2, n - 1) * float(x.std(ddof=1)) / math.sqrt(n)
    return mean, mean - half, mean + half, n


# scipy's quantiles cost about 0.2 ms a call, and a trial asks for one per metric: on the
# driver, between trials, that was a quarter of its time. A study asks for a few distinct ones.
@cache
def _normal_quantile(p: float) -> float:
    return float(stats.norm.ppf(p))


@cache
def _t_quantile(p: float, dof: int) -> float:
    return float(stats.t.ppf(p, dof))
