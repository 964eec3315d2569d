"""finken: a simulator and toolkit for swarms of small indoor quadcopters on MuJoCo."""

from .errors import FinkenError
from .scene import Scene
from .simulation import Readings, Simulation, State

__all__ = ["FinkenError", "Readings", "Scene", "Simulation", "State"]
__version__ = "0.1.0"
