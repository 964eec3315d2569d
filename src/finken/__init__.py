"""finken: a simulator and toolkit for swarms of small indoor quadcopters on MuJoCo."""

from .errors import FinkenError

__all__ = ["FinkenError"]
__version__ = "0.1.0"
