"""``finken bench scale``: building and flying worlds of 1,000 to 30,000 finkens, and a small swarm's fixed cost.

For each N, in a fresh subprocess (so that one N's memory peak does not hide the
next one's), N finkens on the grid of ``finken bench core`` (a room of ~4 m² per
finken):

* ``build_s`` — the world built through the API (``Simulation`` + one
  ``add_finkens``) and from a scene file with N ``[[finkens]]`` entries (written to
  a temporary TOML; the time includes parsing it); ``same_state``: both are the same;
* ``add_one_to_full_pool_s`` — one more finken when the pool is full (it grows by half);
* stepping, interleaved as in ``bench core`` (hovering, every sensor read each step):
  the full stack on one thread and on two (:attr:`finken.simulation.Simulation.threads`),
  and MuJoCo alone as it comes; ``colliding``: finkens the collision filter left in
  MuJoCo's collision detection;
* ``peak_memory_mb`` — the process's VmHWM (resident high-water mark) at the end.

``small`` is the fixed cost at 4 finkens: ``bench core``'s full stack against MuJoCo
alone, and ``bench swarm``'s flying swarm through the episode loop against the core.

``baseline`` (with ``--baseline DIR``, DIR being another checkout's ``src``): the core's
full stack, the flying swarm and its episode at 4, 100 and 1000 finkens, measured by
this code and by that one in alternating subprocesses of the same run (best of each):
what changed, under the same load.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

import mujoco
import numpy as np

from ..scene import Scene
from ..simulation import Simulation
from .core import best_seconds_per_step, full_stack, grid_positions, mujoco_only, rates

#: The finken counts ``--baseline`` compares at.
BASELINE_COUNTS = (4, 100, 1000)


def write_scene_toml(path: Path, scene: Scene, positions: np.ndarray, yaws=None) -> None:
    """A scene file of ``scene``'s room with one ``[[finkens]]`` entry per position."""
    yaws = np.zeros(len(positions)) if yaws is None else np.asarray(yaws, dtype=float)
    lines = [
        f"room_size = [{float(scene.room_size[0])!r}, {float(scene.room_size[1])!r}]",
        f"wall_height = {float(scene.wall_height)!r}",
        f"wall_thickness = {float(scene.wall_thickness)!r}",
    ]
    for (x, y, z), yaw in zip(np.asarray(positions, dtype=float), yaws, strict=True):
        lines += ["[[finkens]]", f"position = [{float(x)!r}, {float(y)!r}, {float(z)!r}]", f"yaw = {float(yaw)!r}"]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def peak_memory_mb() -> float | None:
    """This process's resident high-water mark (VmHWM), in MiB."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return round(int(line.split()[1]) / 1024, 1)
    except OSError:
        pass
    return None


def _timed(build):
    start = time.perf_counter()
    result = build()
    return result, round(time.perf_counter() - start, 3)


def _api_world(scene: Scene, positions: np.ndarray, threads: int = 1) -> Simulation:
    sim = Simulation(scene, seed=0, threads=threads)
    sim.add_finkens(positions)
    return sim


def measure(count: int, steps: int, repeats: int) -> dict:
    """One N, in this process: build times, one growth, stepping rates on one and two threads, memory."""
    scene = Scene.for_finkens(count)
    positions = grid_positions(scene, count)
    api, api_s = _timed(partial(_api_world, scene, positions))
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "scene.toml"
        write_scene_toml(path, scene, positions)
        from_file, file_s = _timed(lambda: Simulation(Scene.from_toml(path), seed=0))
    same = api.world.qpos.tobytes() == from_file.world.qpos.tobytes()
    del from_file
    _, grow_s = _timed(partial(api.add_finken, (0.0, 0.0, 1.0)))
    grown_to = api.world.capacity
    del api
    one, two, bare = (_api_world(scene, positions, threads) for threads in (1, 2, 1))  # full pools, as in bench core
    for sim in (one, two, bare):
        sim.set_commands(throttle=sim.airframe.hover_throttle)
    workloads = {"one": full_stack(one), "two": full_stack(two), "bare": mujoco_only(bare)}
    best = best_seconds_per_step(workloads, steps, repeats)
    dt = one.control_dt
    return {
        "finkens": count,
        "room_size_m": [round(v, 2) for v in scene.room_size],
        "build_s": {"api": api_s, "scene_file": file_s, "same_state": same},
        "add_one_to_full_pool_s": grow_s,
        "grown_capacity": grown_to,
        "control_steps": steps,
        "one_thread": rates(best["one"], count, dt),
        "two_threads": rates(best["two"], count, dt),
        "mujoco_only": rates(best["bare"], count, dt),
        "full_to_mujoco_ratio": {
            "one_thread": round(best["one"] / best["bare"], 3),
            "two_threads": round(best["two"] / best["bare"], 3),
        },
        "colliding": one.world.colliding,
        "peak_memory_mb": peak_memory_mb(),
    }


def steps_for(count: int, quick: bool) -> int:
    """Control steps per repeat: about a second of stepping at 10,000 finkens (less if quick)."""
    budget = 2e5 if quick else 1e6  # finken steps
    return int(np.clip(budget / count, 3, 200))


def small(quick: bool) -> dict:
    """The fixed cost at 4 finkens: bench core's ratio and bench swarm's episode against the core."""
    from . import core, swarm

    steps, repeats = (2000, 3) if quick else (8000, 5)
    c = core.measure(4, steps, repeats)
    s = swarm.measure(4, steps, repeats)
    return {
        "finkens": 4,
        "full_stack": c["full_stack"],
        "mujoco_only": c["mujoco_only"],
        "full_to_mujoco_ratio": c["full_to_mujoco_ratio"],
        "mujoco_as_finken_runs_it": c["mujoco_as_finken_runs_it"],
        "overhead_us": c["overhead_us"],
        "core_full_stack": s["core_full_stack"],
        "flying_swarm_episode": s["flying_swarm_episode"],
        "episode_to_core": s["episode_to_core"],
    }


# ----------------------------------------------------------------- subprocesses
def _child(code: str, pythonpath: str | None = None) -> dict:
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = pythonpath + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    if done.returncode != 0:
        return {"error": (done.stderr.strip().splitlines() or ["failed"])[-1]}
    return json.loads(done.stdout.strip().splitlines()[-1])


#: What a baseline subprocess runs: only API that both this and older versions have.
_COMPARE = """
import json, time
import numpy as np
from finken.bench.core import hovering_simulation, full_stack
from finken.episode import Episode
from finken.swarm.behaviour import SwarmBehaviour
try:
    from finken.bench.swarm import GridSwarm
except ImportError:
    from finken.bench.viewer import GridSwarm
import finken
count, steps, repeats = {count}, {steps}, {repeats}
flying = hovering_simulation(count)
flying.controller = SwarmBehaviour()
episode = Episode(GridSwarm(finkens=count), 0)
workloads = {{"core": full_stack(hovering_simulation(count)), "flying": full_stack(flying),
             "episode": lambda k: [episode.step() for _ in range(k)]}}
for run in workloads.values():
    run(5)
best = dict.fromkeys(workloads, np.inf)
for _ in range(repeats):
    for name, run in workloads.items():
        start = time.perf_counter()
        run(steps)
        best[name] = min(best[name], (time.perf_counter() - start) / steps)
print(json.dumps({{"source": finken.__file__, **{{k: v * 1e3 for k, v in best.items()}}}}))
"""


def baseline(source: str, quick: bool) -> list[dict]:
    """This code against the code in ``source`` (a ``src`` directory), in alternating subprocesses."""
    here = str(Path(__file__).resolve().parents[2])
    results = []
    for count in BASELINE_COUNTS:
        steps = max(3, int((4e3 if quick else 2e4) / count))
        code = _COMPARE.format(count=count, steps=steps, repeats=2 if quick else 3)
        best: dict[str, dict[str, float]] = {"this": {}, "baseline": {}}
        for _ in range(2 if quick else 3):
            for name, path in (("this", here), ("baseline", source)):
                got = _child(code, path)
                if "error" not in got and not got["source"].startswith(str(Path(path).resolve())):
                    got = {"error": f"imported finken from {got['source']}, not from {path}"}
                if "error" in got:
                    return [{"finkens": count, "error": got["error"], "code": name}]
                for key in ("core", "flying", "episode"):
                    best[name][key] = min(best[name].get(key, np.inf), got[key])
        row = {"finkens": count, "control_steps": steps}
        for key, label in (
            ("core", "core_full_stack"),
            ("flying", "flying_swarm"),
            ("episode", "flying_swarm_episode"),
        ):
            before, after = best["baseline"][key], best["this"][key]
            row[label] = {
                "ms_before": round(before, 4),
                "ms_after": round(after, 4),
                "speedup": round(before / after, 2),
            }
        results.append(row)
    return results


def run(counts=(1000, 3000, 10000, 30000), quick: bool = False, baseline_source: str | None = None) -> dict:
    results = []
    for count in counts:
        code = (
            "import json; from finken.bench.scale import measure; "
            f"print(json.dumps(measure({int(count)}, {steps_for(count, quick)}, {2 if quick else 3})))"
        )
        results.append({"finkens": count, **_child(code)})
    out = {
        "benchmark": "scale",
        "control_dt_s": 0.05,
        "physics_dt_s": 0.005,
        "mujoco": mujoco.__version__,
        "cpu_count": os.cpu_count(),
        "load_average": list(os.getloadavg()),
        "results": results,
        "small": small(quick),
    }
    if baseline_source is not None:
        out["baseline"] = {"source": str(Path(baseline_source).resolve()), "results": baseline(baseline_source, quick)}
    out["load_average_end"] = list(os.getloadavg())
    return out
