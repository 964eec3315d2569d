"""The live browser view: a simulation thread (:mod:`.loop`) drawn by a viser server (:mod:`.server`).

``finken run`` (without ``--headless``) uses it; ``finken replay RECORDING`` shows a
recording in the same view (:mod:`.replay`). Import :class:`LiveView` from
:mod:`finken.viewer.server` (it needs viser); the runner needs only numpy.
"""

from __future__ import annotations

from .loop import SPEEDS, TUNABLE, SimulationRunner, Snapshot, swarm_factory

__all__ = ["SPEEDS", "TUNABLE", "SimulationRunner", "Snapshot", "swarm_factory"]
