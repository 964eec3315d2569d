"""``finken bench envs``: agent-steps per second of the batched learning environment, beside its peers.

The workload, the same for everyone: N environments of 4 agents (N = 1, 16, 64), every
agent given a uniformly random action in its action space every step, environments
that end started again as they end (the peers: when their episode ends). One
*agent-step* is one agent's action taken and its observation and reward returned.
Timed after a warm-up, best of three runs of about ``budget`` seconds each, on 1 and 2
cores:

* **finken** — :class:`finken.envs.vector.FinkenVectorEnv` of the swarm task (the
  original room, 4 finkens a world, the command interface, all five sonars of every
  finken, contacts, crashes and their new starts); 2 cores: ``workers=2``. Beside it the
  other physics layout (:mod:`finken.envs.worlds`: one MuJoCo model per room) on
  1 core, which is how the default (all rooms in one model) was chosen;
* **VMAS** (CPU mode) — ``vmas.make_env("navigation", num_envs=N, n_agents=4,
  device="cpu")``, ``env.get_random_action`` for every agent; 2 cores:
  ``torch.set_num_threads(2)`` (VMAS steps all its environments as one batch of
  tensors, so threads are its way to use both cores). VMAS resets nothing by itself;
* **gym-pybullet-drones** — ``MultiHoverAviary(num_drones=4)`` (PyBullet at 240 Hz,
  control at 30 Hz), N of them stepped one after the other in one process,
  ``action_space.sample()``, reset when an episode ends; 2 cores: two processes with
  half of the environments each, at the same time.

Each peer runs in its own interpreter process (``FINKEN_VMAS_PYTHON``,
``FINKEN_PYBULLET_DRONES_PYTHON``; default this one), right after finken's run of the
same case; a peer that is not installed is skipped with the reason. The machine's
load average and the CPU time other processes took during each run
(``other_load_cores``, from ``/proc/stat``) are recorded with every figure.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

ENVS = (1, 16, 64)
CORES = (1, 2)
AGENTS = 4
WARMUP_STEPS = 10


def busy_seconds() -> float | None:
    """CPU seconds all processes have used (Linux), for the load of others during a run."""
    try:
        with open("/proc/stat") as file:
            values = [int(v) for v in file.readline().split()[1:]]
    except OSError:
        return None
    return (values[0] + values[1] + values[2] + values[5] + values[6] + values[7]) / os.sysconf("SC_CLK_TCK")


def process_seconds(pid: int) -> float:
    """CPU seconds a running process has used (Linux; 0 elsewhere)."""
    try:
        with open(f"/proc/{pid}/stat") as file:
            fields = file.read().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def time_steps(step, agents_per_step: int, budget: float, repeats: int = 3, helpers=None) -> dict:
    """Warm up, then the best of ``repeats`` runs of about ``budget`` seconds each.

    ``helpers`` (a function) gives the CPU seconds of helper processes so far (a worker),
    so that their time is not counted as other processes' load.
    """
    for _ in range(WARMUP_STEPS):
        step()
    start = time.perf_counter()
    probe = 0
    while time.perf_counter() - start < budget / 10 or probe < 3:
        step()
        probe += 1
    steps = max(3, int(probe * 10))
    best: dict | None = None
    for _ in range(repeats):
        busy0, own0, helper0 = busy_seconds(), time.process_time(), helpers() if helpers else 0.0
        wall0 = time.perf_counter()
        for _ in range(steps):
            step()
        wall = time.perf_counter() - wall0
        own = time.process_time() - own0 + ((helpers() - helper0) if helpers else 0.0)
        busy1 = busy_seconds()
        other = None if busy0 is None or busy1 is None else max(0.0, (busy1 - busy0 - own) / wall)
        run = {
            "agent_steps_per_s": round(steps * agents_per_step / wall),
            "steps": steps,
            "wall_s": round(wall, 3),
            "cores_busy": round(own / wall, 2),
            "other_load_cores": None if other is None else round(other, 2),
        }
        if best is None or run["agent_steps_per_s"] > best["agent_steps_per_s"]:
            best = run
    best["load_average_1min"] = round(os.getloadavg()[0], 2)
    return best


# --------------------------------------------------------------------------- finken
def finken_case(envs: int, cores: int, budget: float, layout: str = "shared") -> dict:
    import numpy as np

    from ..envs.vector import FinkenVectorEnv

    env = FinkenVectorEnv("swarm", envs, workers=cores, layout=layout)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    draws = [rng.uniform(-1.0, 1.0, (env.num_envs, 4)) for _ in range(64)]
    counter = {"k": 0, "ended": 0, "steps": 0}

    def step() -> None:
        _, _, terminated, truncated, _ = env.step(draws[counter["k"] % 64])
        counter["k"] += 1
        counter["steps"] += 1
        counter["ended"] += int(terminated.sum() + truncated.sum())

    helpers = None
    if env.remote is not None:
        pid = env.remote._process.pid

        def helpers() -> float:
            return process_seconds(pid)

    try:
        result = time_steps(step, env.num_envs, budget, helpers=helpers)
    finally:
        env.close()
    result.update(
        workers=env.workers,
        layout=layout,
        lives_ended_per_step=round(counter["ended"] / max(counter["steps"], 1), 2),
    )
    return result


# ---------------------------------------------------------------------------- peers
PEERS = {
    "vmas": ("vmas", "FINKEN_VMAS_PYTHON", "pip install torch --index-url https://download.pytorch.org/whl/cpu vmas"),
    "gym_pybullet_drones": (
        "gym-pybullet-drones",
        "FINKEN_PYBULLET_DRONES_PYTHON",
        "not on PyPI: install it from its source (pip install -e .; it needs setuptools<81) and name that "
        "interpreter in FINKEN_PYBULLET_DRONES_PYTHON",
    ),
}
_MODULES = {"vmas": "vmas", "gym_pybullet_drones": "gym_pybullet_drones"}


def peer_python(key: str) -> tuple[str | None, str]:
    """(interpreter, version) of a peer, or (None, why not)."""
    distribution, variable, hint = PEERS[key]
    python = os.path.expanduser(os.environ.get(variable, "")) or sys.executable
    probe = (
        "import importlib.metadata as m, importlib.util as u\n"
        f"print(m.version({distribution!r}) if u.find_spec({_MODULES[key]!r}) else '')\n"
    )
    try:
        done = subprocess.run([python, "-c", probe], capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as error:
        return None, f"{variable}={python!r} cannot be run: {error}"
    version = done.stdout.strip().splitlines()[-1] if done.returncode == 0 and done.stdout.strip() else ""
    if not version:
        return None, f"not installed in {python}: {hint}"
    return python, version


def run_peer(key: str, python: str, envs: int, cores: int, budget: float) -> dict:
    with tempfile.TemporaryDirectory(prefix="finken-bench-envs-") as folder:
        out = os.path.join(folder, "result.json")
        command = [python, os.path.abspath(__file__), "--worker", key, "--envs", str(envs)]
        command += ["--cores", str(cores), "--budget", repr(budget), "--out", out]
        env = {**os.environ, "OMP_NUM_THREADS": str(cores), "MKL_NUM_THREADS": str(cores)}
        done = subprocess.run(command, capture_output=True, text=True, cwd=folder, env=env)
        if done.returncode != 0 or not os.path.exists(out):
            tail = " | ".join((done.stderr or done.stdout).strip().splitlines()[-4:])
            return {"error": f"exit {done.returncode}: {tail}"}
        with open(out) as file:
            return json.load(file)


def _vmas(envs: int, cores: int, budget: float) -> dict:  # pragma: no cover - peer interpreter
    import torch

    torch.set_num_threads(cores)
    import vmas

    env = vmas.make_env(scenario="navigation", num_envs=envs, device="cpu", continuous_actions=True, n_agents=4, seed=0)
    env.reset()

    def step() -> None:
        env.step([env.get_random_action(agent) for agent in env.agents])

    result = time_steps(step, envs * len(env.agents), budget)
    result.update(scenario="navigation", torch_threads=cores, torch=torch.__version__)
    return result


def _pbd_envs(envs: int):  # pragma: no cover - peer interpreter
    from gym_pybullet_drones.envs.MultiHoverAviary import MultiHoverAviary

    made = [MultiHoverAviary(num_drones=4) for _ in range(envs)]
    for k, env in enumerate(made):
        env.reset(seed=k)
        env.action_space.seed(k)

    def step() -> None:
        for env in made:
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()

    return made, step


def _pbd(envs: int, cores: int, budget: float) -> dict:  # pragma: no cover - peer interpreter
    if cores == 1 or envs == 1:
        made, step = _pbd_envs(envs)
        result = time_steps(step, envs * 4, budget)
        result.update(processes=1, pyb_freq=made[0].PYB_FREQ, ctrl_freq=made[0].CTRL_FREQ)
        return result
    # two processes with half of the environments each, timed together
    halves = [envs - envs // 2, envs // 2]
    with tempfile.TemporaryDirectory() as folder:
        outs = [os.path.join(folder, f"{k}.json") for k in range(2)]
        commands = [
            [sys.executable, os.path.abspath(__file__), "--worker", "gym_pybullet_drones", "--envs", str(n)]
            + ["--cores", "1", "--budget", repr(budget), "--out", out]
            for n, out in zip(halves, outs, strict=True)
        ]
        running = [subprocess.Popen(c, cwd=folder, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE) for c in commands]
        for process in running:
            process.wait()
        parts = []
        for out in outs:
            with open(out) as file:
                parts.append(json.load(file))
    return {
        "agent_steps_per_s": sum(p["agent_steps_per_s"] for p in parts),
        "processes": 2,
        "parts": parts,
        "load_average_1min": round(os.getloadavg()[0], 2),
    }


def _worker_main(argv: list[str]) -> int:  # pragma: no cover - peer interpreter
    import argparse
    import importlib.metadata as metadata

    parser = argparse.ArgumentParser(description="finken bench envs: one peer's case")
    parser.add_argument("--worker", choices=sorted(PEERS), required=True)
    parser.add_argument("--envs", type=int, required=True)
    parser.add_argument("--cores", type=int, required=True)
    parser.add_argument("--budget", type=float, required=True)
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    result = (_vmas if args.worker == "vmas" else _pbd)(args.envs, args.cores, args.budget)
    result["version"] = metadata.version(PEERS[args.worker][0])
    with open(args.out, "w") as file:
        json.dump(result, file)
    return 0


# ------------------------------------------------------------------------------ run
def run(envs=ENVS, cores=CORES, quick: bool = False) -> dict:
    """Every case, finken first and each installed peer right after it; see the module docs."""
    import mujoco
    import numpy as np

    from ..version import __version__

    budget = 0.3 if quick else 1.5
    load_at_start = [round(v, 2) for v in os.getloadavg()]
    peers: dict[str, dict] = {}
    pythons: dict[str, str] = {}
    for key in PEERS:
        python, what = peer_python(key)
        if python is None:
            peers[key] = {"skipped": what}
        else:
            peers[key], pythons[key] = {"python": python, "version": what}, python
    results = []
    for n in envs:
        for c in cores:
            entry: dict = {"envs": n, "agents_per_env": AGENTS, "cores": c}
            entry["finken"] = finken_case(n, c, budget)
            if c == 1:
                entry["finken_separate_models"] = finken_case(n, 1, budget, layout="separate")
            for key in PEERS:
                entry[key] = run_peer(key, pythons[key], n, c, budget) if key in pythons else dict(peers[key])
            ours = entry["finken"]["agent_steps_per_s"]
            entry["finken_to_peer"] = {
                key: round(ours / entry[key]["agent_steps_per_s"], 2)
                for key in PEERS
                if entry[key].get("agent_steps_per_s")
            }
            results.append(entry)
    return {
        "benchmark": "envs",
        "workload": "N environments of 4 agents, uniformly random actions, ended environments started again",
        "cpus": os.cpu_count(),
        "load_average_at_start": load_at_start,
        "load_average_at_end": [round(v, 2) for v in os.getloadavg()],
        "finken": {"version": __version__, "mujoco": mujoco.__version__, "numpy": np.__version__},
        "peers": peers,
        "results": results,
    }


if __name__ == "__main__":
    _here = os.path.dirname(os.path.abspath(__file__))
    sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _here]
    sys.exit(_worker_main(sys.argv[1:]))
