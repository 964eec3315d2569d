"""Step responses of the swarm behaviour's PIDs: finkens given set-point steps in height and position.

The spec's open problem is the position (x → pitch, y → roll) and height (z →
throttle) PID gains of the swarm behaviour: Ziegler–Nichols failed and the authors
tuned by hand. This scenario measures them the way a control engineer would. Each of
``step.finkens`` finkens (the original airframe) starts at rest at flight height on a
grid 6 m apart (no neighbour within sensor range) and is given, at t = 0, a set point
drawn from the seed: a horizontal step of ``step.position_min`` … ``position_max``
metres in a random direction and a height step of ``height_min`` … ``height_max``
metres up or down. The controller is the behaviour's own
:func:`~finken.swarm.behaviour.adjust_parameters` — the spec's PIDs, limits and
defaults on the behaviour's errors: x and y the set point in the finken's frame, z
the height set point minus the bottom sonar's reading, as the spec forms it. Only the
errors' source differs from the swarm scene (a set point, as a motion-capture rig
would give, instead of the attraction–repulsion of the side sonars).

Summary, per finken then averaged (all normalised by the step's size, so seeds with
other set points compare):

* ``iae_position``, ``iae_height``: ∫|error| dt / |step| (s);
* ``overshoot_position``, ``overshoot_height``: how far it went beyond the set point
  along the step, as a share of the step;
* ``settling_time_position``, ``settling_time_height``: from when on the error stays
  within ``settle_band`` of the step (at least ``settle_floor`` m); the run's duration
  where it never settles;
* contacts by the one rule, as in the swarm scene.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..outputs import write_atomically
from ..parameters import leaf
from ..scenario import SETTLING, STABLE, Scenario, Series, View
from ..scene import Scene
from ..simulation import Simulation
from ..swarm.behaviour import SwarmArrays, adjust_parameters
from ..swarm.config import SwarmConfig

__all__ = ["StepConfig", "StepController", "StepParameters", "StepResponseScenario"]

CSV_NAME = "timeseries.csv"
PNG_NAME = "step.png"
#: Start positions are on this grid (m), far enough apart that no finken senses another.
SPACING = 6.0


@dataclass(frozen=True)
class StepConfig:
    """The set-point steps and how settling is judged."""

    finkens: int = leaf(4, "finkens, each with its own step (at most 9)", minimum=1, maximum=9, option="--finkens")
    position_min: float = leaf(0.5, "smallest horizontal step (m)", above=0)
    position_max: float = leaf(2.0, "largest horizontal step (m)", above=0, maximum=2.5)
    height_min: float = leaf(0.2, "smallest height step, up or down (m)", above=0)
    height_max: float = leaf(0.6, "largest height step (m)", above=0, maximum=1.0)
    settle_band: float = leaf(0.05, "settled within this share of the step", above=0, maximum=1)
    settle_floor: float = leaf(0.02, "… and at least within this many metres", minimum=0)


@dataclass(frozen=True)
class StepParameters(SwarmConfig):
    """The swarm behaviour's configuration (its PIDs, limits, height) and the steps."""

    what = "step-response parameters"
    step: StepConfig = field(default_factory=StepConfig)

    def check(self) -> None:
        super().check()
        s = self.step
        from ..errors import FinkenError

        if s.position_min > s.position_max:
            raise FinkenError(
                f"step.position_min = {s.position_min:g} must not exceed position_max = {s.position_max:g}"
            )
        if s.height_min > s.height_max:
            raise FinkenError(f"step.height_min = {s.height_min:g} must not exceed height_max = {s.height_max:g}")
        if s.height_max >= self.height.value - 0.3:
            raise FinkenError(f"step.height_max = {s.height_max:g} must keep the finkens 0.3 m above the floor")


class StepController:
    """The spec's PIDs (:func:`adjust_parameters`) driving every finken to its set point."""

    def __init__(self, config: StepParameters, targets: np.ndarray) -> None:
        self.config = config
        self.targets = targets  # (n, 3) world set points, row order of the finkens at the start
        self.memory: SwarmArrays | None = None

    def __call__(self, sim: Simulation) -> None:
        if self.memory is None:
            self.memory = SwarmArrays.empty(sim.ids)
        state = sim.state
        yaw = np.radians(state.orientation[:, 2])
        d = self.targets[:, :2] - state.positions[:, :2]
        ex = np.cos(yaw) * d[:, 0] + np.sin(yaw) * d[:, 1]  # along the body's x axis (its back)
        ey = -np.sin(yaw) * d[:, 0] + np.cos(yaw) * d[:, 1]
        ez = self.targets[:, 2] - sim.sense().distances[:, 4]  # the spec's height error: the bottom sonar
        commands = adjust_parameters(np.stack([ex, ey, ez], axis=-1), self.memory, self.config, sim.control_dt)
        sim.set_commands(pitch=commands[:, 0], roll=commands[:, 1], throttle=commands[:, 2])


class StepResponseScenario(Scenario):
    """See the module docs."""

    name = "step-response"
    description = "set-point steps in height and position flown by the swarm behaviour's PIDs"
    Parameters = StepParameters
    duration = 20.0
    outputs = (CSV_NAME, PNG_NAME)
    add_refusal = "the step-response scene has a fixed set of finkens"
    view = View(
        chart_title="error (m)",
        series=(
            Series("position_error_m", "position error (m)", "#d9480f", "m"),
            Series("height_error_m", "height error (m)", "#1971c2", "m"),
        ),
        scales={"x": {"time": False}, "m": {"auto": True}},
        axes=({}, {"scale": "m", "label": "m"}),
        slider_groups=(("PID gains", "pid.", True),),
    )
    parameters: StepParameters

    def build(self, seed: int) -> tuple[Simulation, StepController]:
        p = self.parameters
        s = p.step
        n = s.finkens
        side = math.ceil(math.sqrt(n))
        grid = (np.arange(side) - (side - 1) / 2) * SPACING
        starts = np.array([(x, y, p.height.value) for y in grid for x in grid][:n])
        sim = Simulation(Scene(), seed=seed)
        angle = sim.rng.uniform(0, 2 * math.pi, n)
        reach = sim.rng.uniform(s.position_min, s.position_max, n)
        lift = sim.rng.uniform(s.height_min, s.height_max, n) * sim.rng.choice([-1.0, 1.0], n)
        targets = starts + np.stack([reach * np.cos(angle), reach * np.sin(angle), lift], axis=-1)
        controller = StepController(p, targets)
        sim.controller = controller
        sim.add_finkens(starts)
        self._starts, self._targets = starts, targets
        return sim, controller

    def begin(self, episode) -> None:
        self._positions: list[np.ndarray] = []

    def metrics(self, episode) -> dict[str, float]:
        sim, events = episode.sim, episode.events
        p = sim.state.positions
        self._positions.append(p.copy())
        return {
            "time_s": sim.time,
            "position_error_m": float(np.linalg.norm(p[:, :2] - self._targets[:, :2], axis=1).mean()),
            "height_error_m": float(np.abs(p[:, 2] - self._targets[:, 2]).mean()),
            "new_finken_finken_contacts": events.new_finken_finken,
            "new_finken_wall_contacts": events.new_finken_wall,
            "new_finken_floor_contacts": events.new_finken_floor,
        }

    # ----------------------------------------------------------------- numbers
    def responses(self, episode) -> dict[str, np.ndarray]:
        """Time (T,), and per finken (T, n): the progress along each step (1 = at the set point) and the errors."""
        p = np.asarray(self._positions).reshape(-1, len(self._starts), 3)
        t = np.asarray(episode.log["time_s"])
        step_xy = self._targets[:, :2] - self._starts[:, :2]
        size_xy = np.linalg.norm(step_xy, axis=1)
        unit = step_xy / size_xy[:, None]
        step_z = self._targets[:, 2] - self._starts[:, 2]
        return {
            "time": t,
            "position_progress": np.einsum("tnk,nk->tn", p[:, :, :2] - self._starts[:, :2], unit) / size_xy,
            "height_progress": (p[:, :, 2] - self._starts[:, 2]) / step_z,
            "position_error": np.linalg.norm(p[:, :, :2] - self._targets[:, :2], axis=2),
            "height_error": np.abs(p[:, :, 2] - self._targets[:, 2]),
            "position_size": size_xy,
            "height_size": np.abs(step_z),
        }

    def summary(self, episode) -> dict:
        if not len(episode.log):
            return {"steps": 0}
        r, s = self.responses(episode), self.parameters.step
        t, dt = r["time"], episode.sim.control_dt
        out: dict[str, float | int] = {"steps": len(t), "time": float(t[-1])}
        for axis in ("position", "height"):
            size, error, progress = r[f"{axis}_size"], r[f"{axis}_error"], r[f"{axis}_progress"]
            band = np.maximum(s.settle_band * size, s.settle_floor)
            outside = error > band
            last_out = np.where(outside.any(axis=0), len(t) - 1 - np.argmax(outside[::-1], axis=0), -1)
            settling = np.where(
                last_out == len(t) - 1,
                float(t[-1]),
                np.where(last_out < 0, 0.0, t[np.minimum(last_out + 1, len(t) - 1)]),
            )
            out[f"iae_{axis}"] = float(np.mean(error.sum(axis=0) * dt / size))
            out[f"overshoot_{axis}"] = float(np.mean(np.maximum(progress.max(axis=0) - 1.0, 0.0)))
            out[f"settling_time_{axis}"] = float(np.mean(settling))
            out[f"settled_{axis}"] = float(np.mean(~outside[-1]))
            out[f"{axis}_error_end_m"] = float(error[-1].mean())
        log = episode.log
        out["finken_finken_collisions"] = int(log["new_finken_finken_contacts"].sum())
        out["finken_wall_contacts"] = int(log["new_finken_wall_contacts"].sum())
        out["landings"] = int(log["new_finken_floor_contacts"].sum())
        return out

    def states(self, episode) -> np.ndarray:
        sim = episode.sim
        states = np.full(sim.finken_count, SETTLING, dtype=np.uint8)
        if sim.finken_count == len(self._targets):
            near = np.linalg.norm(sim.state.positions - self._targets, axis=1) < 0.05
            states[near] = STABLE
        return states

    def status(self, metrics, info) -> str:
        return (
            f"position error {metrics.get('position_error_m', math.nan):.3f} m · "
            f"height error {metrics.get('height_error_m', math.nan):.3f} m"
        )

    # ----------------------------------------------------------------- outputs
    def write_outputs(self, episode, out: Path) -> list[Path]:
        if not len(episode.log):
            return []
        csv_path, png_path = out / CSV_NAME, out / PNG_NAME
        write_atomically(csv_path, episode.log.to_csv)
        type(self).compare_plot({"this run": episode}, png_path, title=f"step response, seed {episode.seed}")
        return [csv_path, png_path]

    def report(self, episode) -> list[str]:
        s = self.summary(episode)
        return [
            f"finken: {self.name} scene, {len(self._targets)} finkens, seed {episode.seed}",
            f"  position: IAE {s['iae_position']:.3f} s, overshoot {s['overshoot_position']:.1%}, "
            f"settling {s['settling_time_position']:.2f} s, settled {s['settled_position']:.0%}",
            f"  height:   IAE {s['iae_height']:.3f} s, overshoot {s['overshoot_height']:.1%}, "
            f"settling {s['settling_time_height']:.2f} s, settled {s['settled_height']:.0%}",
            f"  collisions finken–finken {s['finken_finken_collisions']}, walls {s['finken_wall_contacts']}, "
            f"landings {s['landings']}",
        ]

    @classmethod
    def compare_plot(cls, episodes: dict, path: Path, title: str = "") -> None:
        """The normalised responses (1 = the set point) of one or more runs, each finken a line."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        colours = ("#1971c2", "#d9480f", "#2f9e44", "#7048e8")
        fig, axes = plt.subplots(1, 2, figsize=(11, 4), dpi=110, sharey=True)
        for colour, (label, episode) in zip(colours, episodes.items(), strict=False):
            r = episode.scenario.responses(episode)
            s = episode.summary()
            for ax, axis in zip(axes, ("position", "height"), strict=True):
                lines = ax.plot(r["time"], r[f"{axis}_progress"], color=colour, lw=1.1, alpha=0.8)
                lines[0].set_label(
                    f"{label}: IAE {s[f'iae_{axis}']:.2f} s, overshoot {s[f'overshoot_{axis}']:.0%}, "
                    f"settling {s[f'settling_time_{axis}']:.1f} s"
                )
        for ax, axis in zip(axes, ("position", "height"), strict=True):
            ax.axhline(1.0, color="#495057", lw=0.8, ls="--")
            ax.set_xlabel("time (s)")
            ax.set_title(f"{axis} step (each finken; 1 = set point)", fontsize=10)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="lower right")
        axes[0].set_ylabel("progress along the step")
        if title:
            fig.suptitle(title, fontsize=10)
        fig.tight_layout()
        write_atomically(path, lambda p: fig.savefig(p, format="png"))
        plt.close(fig)
