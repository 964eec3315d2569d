"""Evolve a landscape search with CMA-ES (``cma``), every candidate flown in the batched worlds at once.

    pip install -e '.[learn]'        # cma; no PyTorch needed for this one
    python examples/evolve_landscape_cma.py --out runs/cma-landscape

The controller is a small network (4 inputs, 6 tanh units, 2 outputs; 44 weights): it
reads the floor camera (lightness and its change since the last step) and the
finken's velocity in its own frame, and sets the x, y set points of
``finken/LandscapeSearch-v0``'s action (the height is held, the heading kept: every
searcher starts facing the same way, so its own frame is the room's). Its velocity is
its only memory — what the spec's random walk keeps too: its direction while the floor
gets lighter. Every generation flies ``popsize × len(train seeds)`` episodes of the
landscape task (``--train-seconds`` long; the evaluation flies the whole 120 s) as that
many worlds of :class:`finken.envs.batch.BatchedWorlds`, one batched step for all; the
fitness is the mean episode return (the lightness under it every step; a crash −100
and the end).

Written to ``--out`` (refused if it holds a run, unless ``--force``): ``controller.npy``
(of the best candidate ever flown and the final distribution's mean, the one with the
higher return when both fly the training seeds again), ``curve.csv``/``curve.png`` (the mean and best return of every
generation) and ``evaluation.json``: the evolved controller, uniformly random actions,
the untrained network (all weights 0: it holds its place) and the spec's random walk on
held-out seeds (from 10000 on; training never sees them) through the environment
(the walk: ``finken.scenarios.landscape.simulate``), with the success rate and median
time to success as ``finken bench landscape`` reports them.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import cma
import gymnasium as gym
import numpy as np

import finken.envs  # noqa: F401 - registers finken/LandscapeSearch-v0
from finken.envs.batch import BatchedWorlds

try:
    from landscape_evaluation import DURATION, ENV_ID, EVAL_SEED, batched_search, spec_walk, statistics_of
except ImportError:  # run from elsewhere than examples/
    from examples.landscape_evaluation import DURATION, ENV_ID, EVAL_SEED, batched_search, spec_walk, statistics_of

#: lightness, its change, velocity x, y (its own frame)
INPUTS = np.array([18, 19, 14, 15])
HIDDEN = 6
SIZES = [(len(INPUTS), HIDDEN), (HIDDEN,), (HIDDEN, 2), (2,)]
PARAMETERS = sum(int(np.prod(s)) for s in SIZES)
SCALE = np.array([2.0, 50.0, 1.0, 1.0])  # inputs to about ±1


def act(thetas: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """(n, 4) actions of candidates (n, PARAMETERS) for observation rows (n, 20): x, y; no turn."""
    parts, k = [], 0
    for shape in SIZES:
        size = int(np.prod(shape))
        parts.append(thetas[:, k : k + size].reshape(len(thetas), *shape))
        k += size
    w1, b1, w2, b2 = parts
    x = rows[:, INPUTS].astype(np.float64) * SCALE
    hidden = np.tanh(np.einsum("ni,nih->nh", x, w1) + b1)
    out = np.tanh(np.einsum("nh,nha->na", hidden, w2) + b2)
    return np.column_stack([out, np.zeros((len(out), 2))])


def fitness(batch: BatchedWorlds, thetas: np.ndarray, seeds: np.ndarray, steps: int) -> np.ndarray:
    per_world = np.repeat(thetas, len(seeds), axis=0)
    rows = batch.reset(seeds=np.tile(seeds, len(thetas)))
    total = np.zeros(batch.count)
    alive = np.ones(batch.count, dtype=bool)
    for _ in range(steps):
        rows, reward, terminated, truncated, _ = batch.step(act(per_world, rows))
        total += np.where(alive, reward, 0.0)
        alive &= ~(terminated | truncated)
        if not alive.any():
            break
    return total.reshape(len(thetas), len(seeds)).mean(axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generations", type=int, default=40)
    parser.add_argument("--popsize", type=int, default=16)
    parser.add_argument("--train-seeds", type=int, default=6, help="episodes per candidate (seeds 1 … N)")
    parser.add_argument("--eval-seeds", type=int, default=50)
    parser.add_argument("--train-seconds", type=float, default=60.0, help="training episodes' length (default 60)")
    parser.add_argument(
        "--seed", type=int, default=1, help="CMA-ES's own seed (not 0: cma reads 0 as 'from the clock')"
    )
    parser.add_argument("--out", type=Path, default=Path("runs/cma-landscape"))
    parser.add_argument("--evaluate", type=Path, help="only evaluate saved parameters (controller.npy)")
    parser.add_argument("--force", action="store_true", help="overwrite a run already in --out")
    args = parser.parse_args()
    refuse_to_overwrite(args.out, "evaluation.json" if args.evaluate else "curve.csv", args.force)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.evaluate:
        evaluation = evaluate(np.load(args.evaluate), args.eval_seeds)
        result = {"env": ENV_ID, "controller": str(args.evaluate), "evaluation": evaluation}
        (args.out / "evaluation.json").write_text(json.dumps(result, indent=2) + "\n")
        print(json.dumps(result, indent=2))
        return
    options = gym.spec(ENV_ID).kwargs
    steps = int(round(args.train_seconds / 0.05))
    seeds = np.arange(1, args.train_seeds + 1)
    batch = BatchedWorlds(
        "landscape",
        args.popsize * len(seeds),
        action_mode=options["action_mode"],
        height_range=options["height_range"],
        max_steps=steps,
    )
    es = cma.CMAEvolutionStrategy(
        np.zeros(PARAMETERS), 0.5, {"seed": args.seed, "popsize": args.popsize, "verbose": -9}
    )
    curve = []
    start = time.perf_counter()
    for generation in range(1, args.generations + 1):
        candidates = np.array(es.ask())
        values = fitness(batch, candidates, seeds, steps)
        es.tell(list(candidates), list(-values))
        curve.append((generation, generation * len(candidates) * len(seeds), float(values.mean()), float(values.max())))
        print(f"generation {generation}: mean {values.mean():.1f}, best {values.max():.1f}", flush=True)
    # the best candidate ever flown may have been lucky on the few training seeds; the
    # distribution's mean is what the search converged to: fly both again, keep the better
    finalists = {"best candidate": np.asarray(es.result.xbest), "distribution mean": np.asarray(es.result.xfavorite)}
    again = BatchedWorlds(
        "landscape",
        2 * len(seeds),
        action_mode=options["action_mode"],
        height_range=options["height_range"],
        max_steps=steps,
    )
    refit = fitness(again, np.array(list(finalists.values())), seeds, steps)
    chosen = list(finalists)[int(np.argmax(refit))]
    best = finalists[chosen]
    wall = time.perf_counter() - start
    np.save(args.out / "controller.npy", best)
    with open(args.out / "curve.csv", "w") as file:
        file.write("generation,episodes,mean_return,best_return\n")
        file.writelines(f"{g},{e},{m:.3f},{b:.3f}\n" for g, e, m, b in curve)
    plot(curve, args.out / "curve.png")
    evaluation = evaluate(best, args.eval_seeds)
    result = {
        "env": ENV_ID,
        "generations": args.generations,
        "popsize": args.popsize,
        "train_seeds": seeds.tolist(),
        "episodes_flown": curve[-1][1],
        "finalists_on_the_training_seeds": {k: round(float(v), 2) for k, v in zip(finalists, refit, strict=True)},
        "chosen": chosen,
        "training_wall_s": round(wall, 1),
        "load_average": [round(v, 2) for v in os.getloadavg()],
        "evaluation": evaluation,
    }
    (args.out / "evaluation.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


def refuse_to_overwrite(out: Path, name: str, force: bool) -> None:
    """Exit 2 with one line if ``out`` already holds a run's ``name`` (nothing is overwritten by surprise)."""
    if (out / name).exists() and not force:
        print(f"error: {out / name} exists: give another --out or --force to overwrite it", file=sys.stderr)
        raise SystemExit(2)


def evaluate(best: np.ndarray, seeds: int) -> dict:
    """The evolved and the untrained controller, random actions and the spec's walk on held-out seeds."""
    rng = np.random.default_rng(0)
    held_out = [EVAL_SEED + k for k in range(seeds)]
    return {
        "seeds": f"{held_out[0]}…{held_out[-1]}",
        "duration_s": DURATION,
        "evolved (CMA-ES)": statistics_of(
            batched_search(lambda rows: act(np.tile(best, (len(rows), 1)), rows), held_out)
        ),
        "untrained network": statistics_of(
            batched_search(lambda rows: act(np.zeros((len(rows), PARAMETERS)), rows), held_out)
        ),
        "random actions": statistics_of(batched_search(lambda rows: rng.uniform(-1, 1, (len(rows), 4)), held_out)),
        "spec random walk": statistics_of(spec_walk(held_out)),
    }


def plot(curve, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(7, 3.6), dpi=110)
    generations = [c[0] for c in curve]
    axis.plot(generations, [c[2] for c in curve], color="#1971c2", label="population mean")
    axis.plot(generations, [c[3] for c in curve], color="#d9480f", label="best candidate")
    axis.set_xlabel("generation")
    axis.set_ylabel("mean episode return (training seeds)")
    axis.set_title(f"CMA-ES on {ENV_ID} (batched worlds)")
    axis.grid(alpha=0.3)
    axis.legend()
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)


if __name__ == "__main__":
    main()
