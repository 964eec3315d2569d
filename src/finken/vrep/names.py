"""V-REP 3's object names and their ``#`` suffixes.

A copy of a model gets its objects' names with a suffix: ``SimFinken``,
``SimFinken#0``, ``SimFinken#1``, …; a script attached to an object of a copy has
that copy's suffix (``sim_script_name_suffix``, ``"0"``; ``""`` for the original).
V-REP resolved a name given to ``simGetObjectHandle`` (and ``simGetScriptHandle``)
in two steps, and so does :func:`resolve`:

1. from the script (Lua side): if the script has a suffix and the name contains no
   ``#``, the script's suffix is appended — in a script of ``SimFinken#0``,
   ``"SimFinken_sensor_front"`` means ``"SimFinken_sensor_front#0"``;
2. then (C side) a trailing ``#`` is dropped — ``"SimFinken#"`` is the unsuffixed
   ``SimFinken`` from any script, which is how a copy's script reaches the original;
   a name with its own suffix (``"SimFinken#1"``) means that object from any script.
"""

from __future__ import annotations

__all__ = ["resolve", "split_suffix", "with_suffix"]


def resolve(name: str, script_suffix: str) -> str:
    """The object name a script with ``script_suffix`` ("" or digits) means by ``name``."""
    if script_suffix and "#" not in name:
        name = f"{name}#{script_suffix}"
    return name[:-1] if name.endswith("#") else name


def split_suffix(name: str) -> tuple[int, str]:
    """``(suffix number, name without it)``: ``"a#12"`` → ``(12, "a")``; ``-1`` and the name when there is none."""
    base, sign, digits = name.rpartition("#")
    if sign and digits.isdigit() and digits.isascii():
        return int(digits), base
    return -1, name


def with_suffix(base: str, suffix: str) -> str:
    """``base`` with the suffix of a model copy ("" for the original)."""
    return f"{base}#{suffix}" if suffix else base
