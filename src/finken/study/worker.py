"""The Ray task that runs a trial: as little imported as possible, so a worker starts fast.

A worker process imports this module (Ray, finken's scenarios) and nothing of Optuna
or the driver; Ray keeps the process for the next trial, so the import is paid once
per worker.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import ray

from .trial import run_seeds

__all__ = ["trial_task"]


@ray.remote(num_cpus=1, max_retries=3, retry_exceptions=False)
def trial_task(
    reference: str, tree: dict, seeds: list[int], duration: float, marker: str | None, companions: tuple = ()
) -> dict:
    """One trial (or one chunk of held-out seeds) in a Ray worker; records where it ran.

    ``companions`` are (name, reference, tree, seeds, duration) of the study's also-runs.
    """
    started = time.time()
    context = ray.get_runtime_context()
    where = {"node_id": context.get_node_id(), "node_ip": ray.util.get_node_ip_address(), "pid": os.getpid()}
    path = None
    if marker is not None and os.path.isdir(os.path.dirname(marker)):  # the study directory is reachable here
        path = f"{marker}-{os.getpid()}.json"
        with open(path, "w") as file:
            json.dump({**where, "started": started}, file)
    try:
        out = {**run_seeds(reference, tree, seeds, duration), **where}
        out["also"] = {name: run_seeds(*rest) for name, *rest in companions}
        return {**out, "started": started, "ended": time.time()}
    finally:
        if path is not None:
            Path(path).unlink(missing_ok=True)
