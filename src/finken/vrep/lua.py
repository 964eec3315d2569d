"""One sandboxed Lua 5.1 state (lupa), as V-REP 3 gave every script its own.

V-REP 3 ran Lua 5.1, and its scripts depend on it: ``table.getn``, ``math.pow``,
``math.atan2``, the global ``unpack``, and numbers that print as ``"4"`` rather than
``"4.0"`` when concatenated into object names. lupa ships Lua 5.1.5 as
``lupa.lua51``; the plain ``import lupa`` would pick a newer Lua, so it is never used.

The sandbox keeps the language and its pure libraries (``string`` without ``dump``,
``table``, ``math``, ``coroutine``, ``os.time/clock/date/difftime``) and takes away
what reaches outside: ``io``, the rest of ``os``, ``dofile``, ``loadfile``,
``package.loadlib``, C modules, the ``debug`` library (``debug.traceback`` stays:
lupa looks it up on every call into Lua) and lupa's ``python`` module. Touching
``io.open`` or ``os.execute`` is an error that names the call and the line.
``loadstring``/``load`` take source text only: Lua 5.1 has no bytecode verifier, and
lupa's ``mode`` argument is ignored under 5.1, so binary chunks are refused here.
``require`` finds ``name.lua`` (dots are folders) only inside the given module
folders, through :class:`ModuleFinder`.

``math.random`` keeps Lua 5.1's formulas (``lmathlib.c``) but draws its uniform
number from a Python callable — the simulation's seeded generator — instead of the
C library's ``rand()``: one uniform ``u`` in [0, 1) per call whatever the
arguments, ``u`` itself for ``()``, ``floor(u·m) + 1`` for ``(m)`` and
``floor(u·(n − m + 1)) + m`` for ``(m, n)``, so ``math.random(-1, 0)`` is −1 exactly
when ``u < 0.5``. ``math.randomseed`` calls a Python callable instead (the caller
decides what it means; V-REP's layer ignores it, see :mod:`finken.vrep.api`).

Every call into the state runs under an instruction budget (a count hook that raises
once it is used up, and again at every instruction after that, so that ``pcall``
cannot swallow it), so an endless loop in a script stops with its line instead of
hanging the simulation; memory is capped by lupa's ``max_memory``.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from os import PathLike
from pathlib import Path
from typing import Any

from lupa.lua51 import LuaError, LuaMemoryError, LuaRuntime, LuaSyntaxError

from ..errors import FinkenError

__all__ = [
    "INSTRUCTION_BUDGET",
    "MAX_MEMORY",
    "LuaError",
    "LuaState",
    "ModuleFinder",
    "ScriptError",
    "error_message",
]

#: Lua VM instructions one call (one script, one call type) may take before it is stopped.
INSTRUCTION_BUDGET = 20_000_000
#: Memory one Lua state may take (bytes).
MAX_MEMORY = 256 * 1024 * 1024
#: The chunk name of the sandbox's own Lua code: frames from it are skipped in positions.
INTERNAL = "=[finken]"

_MODULE_NAME = re.compile(r"^[A-Za-z0-9_-]+(\.[A-Za-z0-9_-]+)*$")


class ScriptError(FinkenError):
    """A script failed: its own Lua error or a V-REP call it made; the message names the place."""


def _deny_attribute(obj: Any, name: str, is_setting: bool) -> Any:
    raise AttributeError("Python attributes are not reachable from a script")


class ModuleFinder:
    """Finds ``require``'s modules inside a fixed list of folders (and nowhere else).

    ``find(name)`` maps ``a.b`` to ``a/b.lua`` and returns the file's bytes and its
    name, or None and the places looked at. A path that resolves outside its folder
    (``..``, a symbolic link) is not found. Sources are read once per finder: the
    many Lua states of one run share them.
    """

    def __init__(self, folders: Iterable[str | PathLike[str]]) -> None:
        self.folders = tuple(Path(folder).resolve() for folder in folders)
        self._cache: dict[str, tuple[bytes, str] | None] = {}

    def find(self, name: Any) -> tuple[bytes | None, str]:
        if not isinstance(name, str) or not _MODULE_NAME.match(name):
            return None, f"\n\tmodule names are letters, digits, '_', '-' and dots (got {name!r})"
        if name not in self._cache:
            self._cache[name] = self._read(name)
        found = self._cache[name]
        if found is None:
            relative = Path(*name.split(".")).with_suffix(".lua")
            return None, "".join(f"\n\tno file '{folder / relative}'" for folder in self.folders) or (
                "\n\tno module folders are given"
            )
        return found

    def _read(self, name: str) -> tuple[bytes, str] | None:
        relative = Path(*name.split(".")).with_suffix(".lua")
        for folder in self.folders:
            path = (folder / relative).resolve()
            if folder in path.parents and path.is_file():
                return path.read_bytes(), path.name
        return None


# The sandbox, set up once per state. It receives the Python helpers as `...`.
_SETUP = r"""
local find_module, uniform, randomseed, output, refuse = ...
local type, error, tostring, select, byte, concat = type, error, tostring, select, string.byte, table.concat
local floor, tonumber = math.floor, tonumber
local rawloadstring = loadstring

local function text_only(source, chunkname)
  if type(source) ~= "string" then
    return nil, "bad argument #1 to 'loadstring' (string expected, got " .. type(source) .. ")"
  end
  if byte(source, 1) == 27 then return nil, "binary chunks are not allowed in finken's sandbox" end
  return rawloadstring(source, chunkname)
end
loadstring = text_only
load = function(f, chunkname)
  if type(f) == "string" then return text_only(f, chunkname) end
  local parts = {}
  while true do
    local part = f()
    if part == nil or part == "" then break end
    parts[#parts + 1] = part
  end
  return text_only(concat(parts), chunkname)
end

package.loaders = {
  package.loaders[1],
  function(name)
    local source, where = find_module(name)
    if source == nil then return where end
    local chunk, message = text_only(source, "@" .. where)
    if not chunk then error("error loading module '" .. name .. "' from file '" .. where .. "':\n\t" .. message, 0) end
    return chunk
  end,
}
package.path, package.cpath, package.loadlib = "", "", nil
package.loaded.python, python = nil, nil

local function refusing(library, kept)
  return setmetatable(kept, {__index = function(_, key) refuse(library .. "." .. tostring(key)) end})
end
io = refusing("io", {})
os = refusing("os", {time = os.time, clock = os.clock, date = os.date, difftime = os.difftime})
package.loaded.io, package.loaded.os = io, os
dofile = function() refuse("dofile") end
loadfile = function() refuse("loadfile") end
string.dump = nil
local traceback = debug.traceback
debug = {traceback = traceback}
package.loaded.debug = debug
local rawcollect = collectgarbage
collectgarbage = function(option, ...)
  if option == nil or option == "collect" or option == "count" or option == "step" then
    return rawcollect(option, ...)
  end
  error("collectgarbage('" .. tostring(option) .. "') is not available in finken's sandbox", 2)
end

print = function(...)
  local parts = {}
  for i = 1, select("#", ...) do parts[i] = tostring((select(i, ...))) end
  output(concat(parts, "\t"))
end

local function checkint(value, position)
  local number = tonumber(value)
  if number == nil then
    local got = value == nil and "no value" or type(value)
    error("bad argument #" .. position .. " to 'random' (number expected, got " .. got .. ")", 3)
  end
  return number >= 0 and floor(number) or -floor(-number)
end
math.random = function(...)
  local r = uniform()
  local count = select("#", ...)
  if count == 0 then return r end
  if count == 1 then
    local u = checkint((...), 1)
    if u < 1 then error("bad argument #1 to 'random' (interval is empty)", 2) end
    return floor(r * u) + 1
  end
  if count == 2 then
    local l, u = ...
    l, u = checkint(l, 1), checkint(u, 2)
    if l > u then error("bad argument #2 to 'random' (interval is empty)", 2) end
    return floor(r * (u - l + 1)) + l
  end
  error("wrong number of arguments", 2)
end
math.randomseed = function(...) randomseed(...) end
"""

# Helpers kept in locals before the debug library goes: the position of the running
# script, the instruction budget, and a compiler that raises.
_HELPERS = r"""
local getinfo, sethook, error, loadstring, unpack = debug.getinfo, debug.sethook, error, loadstring, unpack
local internal = ...
local function where()
  for level = 2, 40 do
    local info = getinfo(level, "Sl")
    if not info then break end
    if info.what ~= "C" and info.source ~= internal and info.currentline and info.currentline > 0 then
      return info.short_src .. ":" .. info.currentline
    end
  end
  return nil
end
-- Once used up, the hook fires at every instruction: a script that catches the error
-- (pcall) gets it again at its next instruction, so the call ends.
local function exhausted()
  sethook(exhausted, "", 1)
  error("the script used up its instruction budget in one call (an endless loop?)", 2)
end
local function budget(count) if count then sethook(exhausted, "", count) else sethook() end end
-- f under the budget: the hook is set and cleared on the Lua side, one call from Python
local function run(f, count)
  return function(...)
    sethook(exhausted, "", count)
    local results = {f(...)}
    sethook()
    return unpack(results)
  end
end
local function compile(source, chunkname)
  local chunk, message = loadstring(source, chunkname)
  if not chunk then error(message, 0) end
  return chunk
end
return where, budget, compile, run, sethook
"""


class LuaState:
    """A fresh sandboxed Lua 5.1 state; see the module docs.

    ``uniform()`` gives ``math.random``'s numbers, ``randomseed(*args)`` is called by
    ``math.randomseed``, ``output(text)`` receives ``print``'s lines and
    ``refuse(name)`` is called (and must raise) when a script touches a removed
    library function such as ``io.open``.
    """

    def __init__(
        self,
        modules: ModuleFinder,
        uniform: Callable[[], float],
        randomseed: Callable[..., None],
        output: Callable[[str], None],
        refuse: Callable[[str], None],
        *,
        max_memory: int = MAX_MEMORY,
        budget: int = INSTRUCTION_BUDGET,
    ) -> None:
        self.runtime = LuaRuntime(
            register_eval=False,
            register_builtins=False,
            unpack_returned_tuples=True,
            attribute_filter=_deny_attribute,
            max_memory=max_memory,
            encoding="latin-1",  # byte-transparent: binary strings (simPackFloats) pass both ways
        )
        self.budget = int(budget)
        load = self.runtime.eval("loadstring")
        helpers = load(_HELPERS, INTERNAL)(INTERNAL)
        self._where, self._budget, self._compile, self._run, self._sethook = helpers
        load(_SETUP, INTERNAL)(modules.find, uniform, randomseed, output, refuse)
        self.globals = self.runtime.globals()

    def internal_function(self, source: str) -> Any:
        """A chunk of the sandbox's own Lua code as a function (its frames are skipped in positions)."""
        return self._compile(source, INTERNAL)

    def internal(self, source: str, *args: Any) -> Any:
        """Run a chunk of the sandbox's own Lua code with ``args`` as ``...``; returns its results."""
        return self._compile(source, INTERNAL)(*args)

    def compile(self, source: bytes | str, name: str) -> Any:
        """A script's chunk as a Lua function; ``name`` is how positions call it (``name:line``)."""
        if isinstance(source, str):
            source = source.encode("latin-1", errors="replace")
        if source[:1] == b"\x1b":
            raise ScriptError(f"{name} is precompiled Lua bytecode; finken runs Lua source only")
        try:
            return self._compile(source, "@" + name)
        except LuaSyntaxError as error:
            raise ScriptError(_first_line(error)) from None
        except LuaError as error:
            raise ScriptError(_first_line(error)) from None

    def budgeted(self, function: Any) -> Callable[..., Any]:
        """``function`` wrapped so that each call runs under the instruction budget."""
        run = self._run(function, self.budget)

        def call(*args: Any) -> Any:
            try:
                return run(*args)
            finally:
                self._sethook()  # (C, no Lua instruction: clears even an exhausted budget's every-instruction hook)

        return call

    def call(self, function: Any, *args: Any) -> Any:
        """Call a Lua function under the instruction budget; Lua errors raise :class:`LuaError`."""
        self._budget(self.budget)
        try:
            return function(*args)
        finally:
            self._sethook()

    def where(self) -> str | None:
        """``file:line`` of the script code running now (the caller of a V-REP function)."""
        return self._where()

    def table(self, values: Iterable[Any]) -> Any:
        return self.runtime.table_from(list(values))


def _first_line(error: BaseException) -> str:
    """A Lua error's message without lupa's traceback."""
    text = str(error).strip()
    return text.split("\nstack traceback:")[0].strip() or type(error).__name__


def error_message(error: BaseException) -> str:
    """One line for a script's failure: the Lua message, or what a memory error means."""
    if isinstance(error, LuaMemoryError):
        return f"the script used more than {MAX_MEMORY // (1024 * 1024)} MiB of Lua memory"
    return " ".join(_first_line(error).split())
