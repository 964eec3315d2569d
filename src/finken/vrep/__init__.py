"""V-REP 3 compatibility: Finken behaviours written as V-REP Lua child scripts, run unmodified.

The layer, bottom up: :mod:`~finken.vrep.lua` (a sandboxed Lua 5.1 state per
script, lupa), :mod:`~finken.vrep.names` (the ``#`` suffix rules),
:mod:`~finken.vrep.transforms` (V-REP's Euler angles and 3 × 4 matrices),
:mod:`~finken.vrep.objects` (the scene as V-REP objects under the original names),
:mod:`~finken.vrep.snapshot` and :mod:`~finken.vrep.detection` (what the scripts read,
on arrays), :mod:`~finken.vrep.simparams` (script simulation parameters),
:mod:`~finken.vrep.api` (the ``sim…`` functions), :mod:`~finken.vrep.script` (the
child-script call protocol) and :mod:`~finken.vrep.controller` (the scripts as a
simulation's controller). The scenarios ``vrep`` and ``vrep-landscape``
(:mod:`finken.scenarios.vrep`) run them from ``finken run``.
"""

from .api import FUNCTIONS, IGNORED, UI_CALLS, VrepCallError
from .controller import SCRIPTS, VrepController, VrepOptions
from .lua import ScriptError

__all__ = [
    "FUNCTIONS",
    "IGNORED",
    "SCRIPTS",
    "UI_CALLS",
    "ScriptError",
    "VrepCallError",
    "VrepController",
    "VrepOptions",
]
