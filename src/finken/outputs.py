"""Where runs write their files, without ever overwriting a user's earlier results."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path


def fresh_default_directory(base: Path, names: Iterable[str]) -> Path:
    """``base``, or ``base-2``, ``base-3``, … : the first that holds none of ``names`` yet.

    Only for default output directories; an explicit ``--out`` is taken as given (and
    guarded by ``--force``), so running a scene twice never fails and never
    overwrites the first run.
    """
    names = tuple(names)
    candidate, k = base, 1
    while any((candidate / name).exists() for name in names):
        k += 1
        candidate = base.with_name(f"{base.name}-{k}")
    return candidate
