"""Script simulation parameters: what ``simSet/GetScriptSimulationParameter`` read and write.

In V-REP 3 a script's parameters are declared in the scene (a name, a value) and a
script can only set the ones that exist (``simSetScriptSimulationParameter`` returns
how many it set, 0 for an unknown name). The Finken model script declares
``pitch`` 0, ``yaw`` 0, ``roll`` 0 (degrees), ``throttle`` 50 (percent) and
``particlesAreVisible``, ``simulateParticles``, ``fakeShadow`` (true); each of the
four propeller scripts ``particleVelocity`` (the rotor's mixer output, hovering at
2.92825) and its particle settings.

Values. V-REP kept every value as text — a number as Lua's ``tostring`` prints it,
14 significant digits — and read it back with a guess (``"true"``/``"false"`` are
booleans, a number's text is a number rounded to float32, anything else a string).
With ``precision="double"`` (the default) a number stays the double the script
gave, so commands reach the airframe unrounded; with ``precision="float32"`` a
number goes through V-REP's text and float32, as in V-REP. Strings are guessed on
reading in both. The model's four command parameters and ``particleVelocity`` live
in the controller's arrays (``cells``), so all finkens' commands are gathered in
one step; they must be numbers (or numeric text).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["MODEL_PARAMETERS", "PROPELLER_PARAMETERS", "ScriptParameters", "lua_number_text"]

#: The Finken model script's parameters besides the four commands (the scenes' values).
MODEL_PARAMETERS: dict[str, Any] = {"particlesAreVisible": True, "simulateParticles": True, "fakeShadow": True}
#: A propeller script's parameters besides particleVelocity (the scenes' values).
PROPELLER_PARAMETERS: dict[str, Any] = {
    "particleCountPerSecond": 430.0,
    "particleSize": 1.0,
    "particleDensity": 8500.0,
    "particleScatteringAngle": 30.0,
    "particlesAreVisible": True,
    "particleLifeTime": 0.5,
    "maxParticleCount": 50.0,
    "simulateParticles": True,
}


def lua_number_text(value: float) -> str:
    """A number as Lua 5.1's ``tostring`` prints it (``%.14g``)."""
    if math.isnan(value):
        return "nan" if math.copysign(1.0, value) > 0 else "-nan"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return f"{value:.14g}"


def guess(text: str, float32: bool = True) -> Any:
    """V-REP's reading of a parameter's text: nil, a boolean, a number (float32 as V-REP's), or the text."""
    if text == "nil":
        return None
    if text in ("true", "false"):
        return text == "true"
    try:
        number = float(text)
    except ValueError:
        return text
    return float(np.float32(number)) if float32 else number


class ScriptParameters:
    """One script's parameters: ``values`` by name, some of them array ``cells``."""

    def __init__(
        self,
        values: dict[str, Any],
        cells: dict[str, tuple[np.ndarray, tuple[int, ...]]] | None = None,
        precision: str = "double",
        on_set: dict[str, Any] | None = None,
    ) -> None:
        self.values = dict(values)
        self.cells = cells or {}
        self.float32 = precision == "float32"
        self.on_set = on_set or {}

    def names(self) -> list[str]:
        return list(self.cells) + list(self.values)

    def __contains__(self, name: str) -> bool:
        return name in self.cells or name in self.values

    def get(self, name: str, force_string: bool = False) -> Any:
        if name in self.cells:
            array, index = self.cells[name]
            value: Any = float(array[index])
        elif name in self.values:
            value = self.values[name]
        else:
            return None
        if force_string:
            return _text(value)
        return guess(value, self.float32) if isinstance(value, str) else value

    def set(self, name: str, value: Any) -> bool:
        """Store ``value`` (a number or a string) under an existing ``name``; False if there is none.

        Raises ValueError for a command cell given something that is not a number.
        """
        if name in self.cells:
            number = _as_number(value, self.float32)
            if number is None:
                raise ValueError(f"the Finken model's {name!r} must be a number, got {value!r}")
            if self.float32:
                number = float(np.float32(float(lua_number_text(number))))
            array, index = self.cells[name]
            array[index] = number
            hook = self.on_set.get(name)
            if hook is not None:
                hook()
            return True
        if name not in self.values:
            return False
        if isinstance(value, (int, float)) and not isinstance(value, bool) and self.float32:
            value = lua_number_text(float(value))
        self.values[name] = float(value) if isinstance(value, int) and not isinstance(value, bool) else value
        return True


def _as_number(value: Any, float32: bool) -> float | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        guessed = guess(value.strip(), float32)
        return guessed if isinstance(guessed, float) else None
    return None


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return lua_number_text(value)
    return str(value)
