"""User-facing errors: anything a user can get wrong raises ``FinkenError``.

The command line turns a ``FinkenError`` into a one-line message and exit code 2,
so messages must name the file, key or value and say what was expected.
"""

from __future__ import annotations

import pickle


class FinkenError(ValueError):
    """A bad input (value, key, file) that the user can fix."""


#: What unpickling a damaged or foreign file raises (a saved simulation, a checkpoint).
UNPICKLING_ERRORS = (pickle.UnpicklingError, EOFError, AttributeError, ImportError, TypeError, ValueError)
