"""Sensors: exact cone proximity sensors and the bottom ray, vectorized over the swarm."""

from .proximity import (
    HIT_FINKEN,
    HIT_FLOOR,
    HIT_NONE,
    HIT_WALL,
    ProximitySensors,
    RawReadings,
)

__all__ = ["HIT_FINKEN", "HIT_FLOOR", "HIT_NONE", "HIT_WALL", "ProximitySensors", "RawReadings"]
