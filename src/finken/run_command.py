"""``finken run``: run a scene headless and print a short summary."""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from tqdm import tqdm

from .errors import FinkenError
from .scene import Scene
from .simulation import Simulation

START_HEIGHT = 2.4


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive number")
    return value


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must not be negative")
    return value


def _seed(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed {text!r} is not an integer") from None


def register(subparsers) -> None:
    parser = subparsers.add_parser("run", help="run a scene (the swarm room by default)")
    parser.add_argument("--headless", action="store_true", help="run without the live view")
    parser.add_argument("--duration", type=_positive_float, default=10.0, help="simulated seconds (default 10)")
    parser.add_argument("--finkens", type=_count, default=4, help="finkens at the start (default 4)")
    parser.add_argument("--seed", type=_seed, default=0, help="random seed (default 0)")
    parser.add_argument("--scene", metavar="FILE", help="load the room (and finkens) from a TOML scene file")
    parser.set_defaults(func=run)


def start_simulation(scene: Scene, finkens: int, seed: int) -> Simulation:
    """The scene's own finkens plus ``finkens`` more by the original placement rule at 2.4 m."""
    sim = Simulation(scene, seed=seed)
    for _ in range(finkens):
        x, y, _z = sim.placement_position()
        sim.add_finken((x, y, START_HEIGHT))
    return sim


def run(args) -> int:
    scene = Scene.from_toml(args.scene) if args.scene else Scene()
    sim = start_simulation(scene, args.finkens, args.seed)
    if sim.finken_count == 0:
        raise FinkenError("nothing to simulate: the scene has no finkens and --finkens is 0")
    sim.set_commands(throttle=sim.airframe.hover_throttle)
    steps = int(round(args.duration / sim.control_dt))
    start_heights = sim.state.positions[:, 2].copy()
    collisions = 0
    seen = np.zeros(4)
    start = time.perf_counter()
    for _ in tqdm(range(steps), desc="simulating", unit="step", disable=None, leave=False):
        sim.step()
        readings = sim.sense()
        seen += np.sum(~np.isnan(readings.distances[:, :4]), axis=0)
        collisions += int(np.sum(np.any(sim.contacts() >= 0, axis=1)))
    wall = time.perf_counter() - start
    state = sim.state
    drift = np.abs(state.positions[:, 2] - start_heights)
    readings = sim.sense()
    print(f"finken: hovering swarm room, {sim.finken_count} finkens, seed {sim.seed}")
    print(f"  simulated {sim.time:.2f} s in {wall:.2f} s wall time ({sim.time / wall:.0f}x real time)")
    print(f"  height drift: max {drift.max():.4f} m; finken contacts: {collisions}")
    print("  side sensors detecting something (share of steps): "
          + ", ".join(f"{name} {share:.0%}" for name, share in zip(("front", "back", "left", "right"),
                                                                      seen / max(steps * sim.finken_count, 1))))
    for finken_id in state.ids[:8]:
        r = readings.of(int(finken_id))
        hits = readings.hits_of(int(finken_id))
        text = ", ".join(f"{k} {getattr(r, k):.2f} m ({hits[k][0]})" if getattr(r, k) is not None else f"{k} -"
                         for k in ("front", "back", "left", "right", "bottom"))
        print(f"  {sim.name_of(int(finken_id))}: {text}")
    return 0
