"""The Lua 5.1 sandbox of finken.vrep: V-REP 3's Lua, nothing outside the scripts' folders, our math.random."""

import numpy as np
import pytest
from lupa.lua51 import LuaError

from finken.vrep.lua import LuaState, ModuleFinder, ScriptError, error_message


class Refused(Exception):
    pass


def state(tmp_path=None, draws=None, printed=None, seeds=None, **options):
    folders = [tmp_path] if tmp_path is not None else []
    draws = draws if draws is not None else iter(np.random.default_rng(0).random(1000))

    def refuse(name):
        raise Refused(name)

    return LuaState(
        ModuleFinder(folders),
        lambda: float(next(draws)),
        lambda *args: seeds.append(args) if seeds is not None else None,
        printed.append if printed is not None else (lambda text: None),
        refuse,
        **options,
    )


def run(lua, source, name="t.lua"):
    return lua.call(lua.compile(source, name))


def test_it_is_lua_51_as_v_rep_3_ran_it():
    lua = state()
    assert run(lua, "return _VERSION") == "Lua 5.1"
    # what V-REP 3 scripts rely on: table.getn, math.pow, math.atan2, the global unpack, "4" not "4.0"
    assert run(lua, "return table.getn({1, 2, 3}), math.pow(2, 10), unpack({7, 8})") == (3, 1024, 7, 8)
    assert run(lua, "return 'SimFinken#' .. 4, tostring(2.5), math.atan2(1, 1) * 4") == ("SimFinken#4", "2.5", np.pi)


def test_print_goes_to_the_host_tab_joined():
    printed = []
    run(state(printed=printed), "print('a', 1, nil, true, 2.5)")
    assert printed == ["a\t1\tnil\ttrue\t2.5"]


@pytest.mark.parametrize("call", ["io.open('x')", "os.execute('ls')", "os.remove('x')", "dofile('x.lua')"])
def test_outside_calls_are_refused_by_name(call):
    with pytest.raises(Refused) as refused:
        run(state(), f"return {call}")
    assert str(refused.value) == call.split("(")[0]


def test_what_reaches_outside_is_gone():
    lua = state()
    assert run(lua, "return python, string.dump, package.loadlib, debug.getinfo, debug.sethook") == (None,) * 5
    assert run(lua, "return type(os.time()), type(os.clock()), type(debug.traceback)") == (
        "number",
        "number",
        "function",
    )
    with pytest.raises(LuaError, match="collectgarbage"):
        run(lua, "collectgarbage('stop')")


def test_binary_chunks_are_refused():
    lua = state()
    assert run(lua, "return loadstring(string.char(27) .. 'LuaQ')") == (
        None,
        "binary chunks are not allowed in finken's sandbox",
    )
    with pytest.raises(ScriptError, match="bytecode"):
        lua.compile(b"\x1bLuaQ\x00", "compiled.luac")
    assert run(lua, "return loadstring('return 1 + 1')()") == 2


def test_require_finds_modules_only_in_the_given_folders(tmp_path):
    (tmp_path / "pkg").mkdir()
    (tmp_path / "helper.lua").write_text("answer = 42\nreturn {name = ...}")
    (tmp_path / "pkg" / "inner.lua").write_text("return 'inner'")
    (tmp_path.parent / "outside.lua").write_text("return 'outside'")
    lua = state(tmp_path)
    assert run(lua, "local m = require 'helper' return m.name, answer, require('helper') == m") == ("helper", 42, True)
    assert run(lua, "return require 'pkg.inner'") == "inner"
    assert run(lua, "return require('math') == math") is True
    for name in ("outside", "../outside", "nothere"):
        with pytest.raises(LuaError, match=f"module '{name}' not found"):
            run(lua, f"require '{name}'")


def test_an_endless_loop_stops_at_its_line():
    lua = state(budget=100_000)
    with pytest.raises(LuaError) as error:
        run(lua, "local x = 0\nwhile true do\n  x = x + 1\nend", "loop.lua")
    assert error_message(error.value).startswith("loop.lua:3: the script used up its instruction budget")
    assert run(lua, "return 1") == 1  # the state is usable afterwards
    # a script that catches the error (pcall) cannot go on: it comes again at its next instruction
    swallow = "local n = 0\nwhile n < 1000 do\n  n = n + 1\n  pcall(function() while true do end end)\nend\nreturn n"
    with pytest.raises(LuaError) as error:
        run(lua, swallow, "swallow.lua")
    assert "swallow.lua:" in error_message(error.value) and "instruction budget" in error_message(error.value)
    assert run(lua, "return 2") == 2


def test_errors_name_the_file_and_line():
    lua = state()
    with pytest.raises(ScriptError, match=r"^bad\.lua:2: .*near"):
        lua.compile("local a = 1\nlocal = 2", "bad.lua")
    with pytest.raises(LuaError) as error:
        run(lua, "\n\nlocal t = nil\nreturn t.x", "nil.lua")
    assert error_message(error.value) == "nil.lua:4: attempt to index local 't' (a nil value)"


def test_math_random_keeps_lua_51s_formulas_on_the_hosts_uniforms():
    u = [0.0, 0.49999, 0.5, 0.99999, 0.25, 0.75, 0.1, 0.3]
    lua = state(draws=iter(u))
    got = run(lua, "return math.random(-1, 0), math.random(-1, 0), math.random(0, 1), math.random(0, 1), "
                   "math.random(4), math.random(4), math.random(), math.random(-4.7, 4.9)")  # fmt: skip
    # floor(u·(n − m + 1)) + m, floor(u·m) + 1, u itself; arguments truncated toward zero (-4.7 → -4)
    assert got == (-1, -1, 1, 1, 2, 4, 0.1, -4 + int(0.3 * 9))


def test_math_random_draws_once_per_call_even_when_the_arguments_are_wrong():
    draws = iter(np.arange(10) / 10)
    lua = state(draws=draws)
    for call, message in (("math.random(0)", "#1 to 'random' (interval is empty)"),
                          ("math.random(3, 2)", "#2 to 'random' (interval is empty)"),
                          ("math.random(1, 2, 3)", "wrong number of arguments"),
                          ("math.random('x')", "#1 to 'random' (number expected, got string)")):  # fmt: skip
        with pytest.raises(LuaError, match=message.replace("(", r"\(").replace(")", r"\)")):
            run(lua, call)
    assert next(draws) == 0.4  # four calls, four draws


def test_math_randomseed_is_handed_to_the_host():
    seeds = []
    run(state(seeds=seeds), "math.randomseed(42) math.randomseed(os.time())")
    assert len(seeds) == 2 and seeds[0] == (42,)
