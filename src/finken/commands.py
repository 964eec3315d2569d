"""Which sub-commands the ``finken`` command has: one ``register`` function each."""

from __future__ import annotations

from .bench.command import register as register_bench
from .landscape.command import register as register_landscape
from .recording_command import register as register_video
from .run_command import register as register_run
from .viewer.command import register as register_replay

REGISTRY: list = [register_run, register_bench, register_landscape, register_video, register_replay]
