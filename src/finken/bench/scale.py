"""``finken bench scale``: building and stepping worlds of 1,000 to 30,000 finkens.

For each N, in a fresh subprocess (so that one N's memory peak does not hide the
next one's): N finkens on the grid of ``finken bench core`` (a room of ~4 m² per
finken) are built through the API (``Simulation`` + one ``add_finkens``) and from a
scene file with N ``[[finkens]]`` entries (written to a temporary TOML; the time
includes parsing it), and one finken is added to the full pool (it grows by half).
Two fresh worlds of N are then stepped, with the full stack (``sim.step();
sim.sense()``) and by MuJoCo alone, interleaved as in ``bench core``. ``peak_memory_mb`` is the process's
VmHWM (resident high-water mark, C allocations included) at the end.

``two_threads`` is reserved for stepping on both cores (MuJoCo's thread pool, numba's
``prange`` in the sensor and attitude kernels): not measured here, see the scale
issue's notes; it is ``null``.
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


def measure(count: int, steps: int, repeats: int) -> dict:
    """One N, in this process: build times, one growth, stepping rates, memory."""
    scene = Scene.for_finkens(count)
    positions = grid_positions(scene, count)
    api, api_s = _timed(lambda: _api_world(scene, positions))
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "scene.toml"
        write_scene_toml(path, scene, positions)
        from_file, file_s = _timed(lambda: Simulation(Scene.from_toml(path), seed=0))
    same = api.world.qpos.tobytes() == from_file.world.qpos.tobytes()
    del from_file
    _, grow_s = _timed(partial(api.add_finken, (0.0, 0.0, 1.0)))
    grown_to = api.world.capacity
    del api
    full, bare = _api_world(scene, positions), _api_world(scene, positions)  # full pools, as in bench core
    for sim in (full, bare):
        sim.set_commands(throttle=sim.airframe.hover_throttle)
    best = best_seconds_per_step({"full": full_stack(full), "bare": mujoco_only(bare)}, steps, repeats)
    return {
        "finkens": count,
        "room_size_m": [round(v, 2) for v in scene.room_size],
        "build_s": {"api": api_s, "scene_file": file_s, "same_state": same},
        "add_one_to_full_pool_s": grow_s,
        "grown_capacity": grown_to,
        "control_steps": steps,
        "full_stack": rates(best["full"], count, full.control_dt),
        "mujoco_only": rates(best["bare"], count, bare.control_dt),
        "two_threads": None,
        "peak_memory_mb": peak_memory_mb(),
    }


def _api_world(scene: Scene, positions: np.ndarray) -> Simulation:
    sim = Simulation(scene, seed=0)
    sim.add_finkens(positions)
    return sim


def steps_for(count: int, quick: bool) -> int:
    """Control steps per repeat: about a second of stepping at 10,000 finkens (less if quick)."""
    budget = 2e5 if quick else 1e6  # finken steps
    return int(np.clip(budget / count, 3, 200))


def run(counts=(1000, 3000, 10000, 30000), quick: bool = False) -> dict:
    results = []
    for count in counts:
        code = (
            f"import json; from finken.bench.scale import measure; "
            f"print(json.dumps(measure({int(count)}, {steps_for(count, quick)}, {2 if quick else 3})))"
        )
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=dict(os.environ))
        if done.returncode != 0:
            results.append({"finkens": count, "error": done.stderr.strip().splitlines()[-1:]})
        else:
            results.append(json.loads(done.stdout.strip().splitlines()[-1]))
    return {
        "benchmark": "scale",
        "control_dt_s": 0.05,
        "physics_dt_s": 0.005,
        "mujoco": mujoco.__version__,
        "cpu_count": os.cpu_count(),
        "results": results,
    }
