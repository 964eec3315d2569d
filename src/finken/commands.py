"""Which sub-commands the ``finken`` command has: one ``register`` function each."""

from __future__ import annotations

REGISTRY: list = []
