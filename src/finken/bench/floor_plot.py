"""The figure of ``finken bench floor --plot FILE``: the floor problem in four panels."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

_COLOURS = {"raw": "#868e96", "spec_radians": "#2f9e44", "spec_degrees": "#e03131", "exact": "#1971c2"}
_LABELS = {
    "raw": "bottom reading (the spec's rule)",
    "spec_radians": "spec formula, radians",
    "spec_degrees": "spec formula, degrees into tan",
    "exact": "bottom·cos(pitch)·cos(roll)",
}


def draw(results: list[dict], series: dict, path: str, estimates) -> None:
    """``estimates(bottom, pitch, roll)`` is :func:`finken.bench.floor.estimates` (passed in: no import cycle)."""
    fig, axes = plt.subplots(2, 2, figsize=(13, 8.5))
    name = next(iter(series))
    off, _on, _radians, degrees = series[name]

    ax = axes[0, 0]
    first = off["id"] == off["id"].min()
    t, z = off["t"][first], off["z"][first]
    est = estimates(off["bottom"][first], off["pitch"][first], off["roll"][first])
    for key in ("raw", "spec_degrees", "exact"):
        ax.plot(t, (est[key] - z) * 100, color=_COLOURS[key], label=_LABELS[key], linewidth=1.0)
    ax.set_ylim(-60, 10)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("estimate − true height (cm)")
    ax.set_title(f"one finken's height estimates ({name}, spec's flight, seed 0)")
    ax.legend(fontsize=8, loc="lower left")

    ax = axes[0, 1]
    for data, colour, label in (
        (off, "#1971c2", "spec's rule (bottom reading)"),
        (degrees, "#e03131", "spec formula, degrees"),
    ):
        for fid in np.unique(data["id"]):
            rows = data["id"] == fid
            ax.plot(data["t"][rows], data["z"][rows], color=colour, linewidth=0.9, label=label if fid == 0 else None)
    ax.set_yscale("log")
    ax.set_ylim(0.1, 100)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("true height (m)")
    ax.set_title(f"flying by it: the four finkens' heights ({name}, seed 0)")
    ax.legend(fontsize=8)

    ax = axes[1, 0]
    cases = [r for r in results if r["floor_rules_on_the_spec_flight"]["floor_returns"]]
    rules = [k for k in cases[0]["floor_rules_on_the_spec_flight"] if k != "floor_returns"] if cases else []
    width = 0.8 / max(len(rules), 1)
    for k, rule in enumerate(rules):
        recall = [r["floor_rules_on_the_spec_flight"][rule]["recall"] or 0.0 for r in cases]
        precision = [r["floor_rules_on_the_spec_flight"][rule]["precision"] or 0.0 for r in cases]
        x = np.arange(len(cases)) + k * width
        ax.bar(x, recall, width * 0.9, label=f"{rule}: recall", alpha=0.9)
        ax.scatter(x, precision, color="black", marker="_", s=200, zorder=3, label="precision" if k == 0 else None)
    ax.set_xticks(np.arange(len(cases)) + width * (len(rules) - 1) / 2, [r["case"] for r in cases])
    ax.set_ylim(0, 1.05)
    ax.set_title("floor rules on the same side readings (true floor returns)")
    ax.legend(fontsize=7, ncol=2, loc="center right")

    ax = axes[1, 1]
    flights = ("flight_tilt_compensation_off", "flight_tilt_compensation_on", "flight_spec_formula_degrees")
    labels = ("spec's rule", "tilt_compensation", "spec formula, degrees")
    width = 0.8 / len(flights)
    for k, (key, label) in enumerate(zip(flights, labels, strict=True)):
        values = [r[key]["height_error_median_m"] * 100 for r in results]
        ax.bar(np.arange(len(results)) + k * width, values, width * 0.9, label=label)
    ax.set_yscale("log")
    ax.set_xticks(np.arange(len(results)) + width, [r["case"] for r in results])
    ax.set_ylabel("median |true height − target| (cm)")
    ax.set_title("flying by each height")
    ax.legend(fontsize=8)

    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)
