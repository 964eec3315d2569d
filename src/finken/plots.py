"""Plots of a swarm run, drawn with matplotlib's Agg backend (no display needed).

The original scene drew the SSE in a graph while it ran; :func:`plot_sse` draws the
same curve for a whole run into a PNG file. It uses matplotlib's object API
(``Figure`` + ``FigureCanvasAgg``), so it never touches pyplot's global state or the
user's interactive backend.
"""

from __future__ import annotations

from os import PathLike
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["plot_sse"]


def plot_sse(
    times: Any,
    sse: Any,
    mse: Any,
    path: str | PathLike[str],
    *,
    finkens: Any = None,
    title: str = "Swarm error over time",
) -> None:
    """Save a PNG: the SSE over time (top panel) and the MSE (bottom panel).

    ``times``, ``sse`` and ``mse`` are equally long 1-d arrays (s, m², m²); NaN
    values leave gaps. If ``finkens`` (the finken count per step) is given, a dotted
    vertical line marks each step where the count changed (a finken was added or
    removed) and the count is drawn on a secondary axis of the SSE panel, because
    the SSE is a *sum* over all sensors and jumps with every new finken. A count
    that never changes is not drawn.
    """
    t = np.asarray(times, dtype=float)
    sse = np.asarray(sse, dtype=float)
    mse = np.asarray(mse, dtype=float)
    if not (t.shape == sse.shape == mse.shape and t.ndim == 1):
        raise ValueError(f"times, sse and mse must be 1-d and equally long, got {t.shape}, {sse.shape}, {mse.shape}")

    figure = Figure(figsize=(9, 6), dpi=100, layout="constrained")
    FigureCanvasAgg(figure)
    top, bottom = figure.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    top.plot(t, sse, color="tab:blue", linewidth=1.2, label="SSE")
    top.set_ylabel("SSE (m²)")
    top.set_title(title)
    top.grid(True, alpha=0.3)
    bottom.plot(t, mse, color="tab:orange", linewidth=1.2, label="MSE")
    bottom.set_ylabel("MSE (m²)")
    bottom.set_xlabel("simulated time (s)")
    bottom.grid(True, alpha=0.3)
    for axes in (top, bottom):
        axes.set_ylim(bottom=0)
        if len(t):
            axes.set_xlim(min(0.0, float(t[0])), float(t[-1]))

    count = None if finkens is None else np.asarray(finkens, dtype=float)
    if count is not None and count.shape != t.shape:
        raise ValueError(f"finkens must have the shape of times {t.shape}, got {count.shape}")
    if count is not None and len(count) and np.nanmin(count) != np.nanmax(count):
        changes = np.flatnonzero(np.diff(count) != 0) + 1
        for k in changes:
            for axes in (top, bottom):
                axes.axvline(t[k], color="grey", linestyle=":", linewidth=0.8)
        twin = top.twinx()
        twin.step(t, count, where="post", color="tab:green", linewidth=0.9, alpha=0.7, label="finkens")
        twin.set_ylabel("finkens", color="tab:green")
        twin.tick_params(axis="y", colors="tab:green")
        twin.set_ylim(0, max(float(np.nanmax(count)) if len(count) else 1.0, 1.0) * 1.15)
        twin.yaxis.get_major_locator().set_params(integer=True)
        lines = top.get_lines()[:1] + twin.get_lines()
        top.legend(lines, [line.get_label() for line in lines], loc="upper right")
    else:
        top.legend(loc="upper right")
    bottom.legend(loc="upper right")
    figure.savefig(path, format="png")
