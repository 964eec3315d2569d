"""The live view's simulation runner (no browser): pacing, pause, speed, add, reset, sliders,
and the server-side guard against malformed browser messages."""

import math
import time

import numpy as np
import pytest

from finken import FinkenError
from finken.scene import Scene
from finken.viewer.loop import CRASHED, STABLE, TUNABLE, SimulationRunner, swarm_factory


def runner(**kwargs):
    return SimulationRunner(swarm_factory(Scene(), finkens=4, seed=1), **kwargs)


def wait_until(predicate, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


def test_commands_apply_between_steps_without_a_thread():
    r = runner()
    assert r.latest().finken_count == 4 and r.latest().time == 0.0
    r.add_finken()
    r.set_parameter("attraction_repulsion.a", 1.5)
    assert r.behaviour.config.attraction_repulsion.a == 1.0  # queued, not yet applied
    assert r.flush()
    assert r.sim.finken_count == 5 and r.latest().finken_count == 5
    assert r.behaviour.config.attraction_repulsion.a == 1.5
    # The new finken is placed by the original rule: integer x, y in [-4, 4], z = 2.5.
    x, y, z = r.sim.state.positions[-1]
    assert z == 2.5 and x == int(x) and y == int(y) and abs(x) <= 4 and abs(y) <= 4


def test_real_time_pacing_and_speed():
    r = runner().start()
    try:
        # Upper bounds are the point (pacing holds the simulation back); the lower bounds
        # are loose because a loaded 2-core machine may not give the thread a whole core.
        time.sleep(1.0)
        t1 = r.latest().time
        assert 0.5 <= t1 <= 1.25, t1  # real time by default
        assert 0.5 <= r.latest().real_time_factor <= 1.25
        r.set_speed(4.0)
        r.flush()
        start_sim, start_wall = r.latest().time, time.perf_counter()
        time.sleep(1.0)
        rate = (r.latest().time - start_sim) / (time.perf_counter() - start_wall)
        assert 2.0 <= rate <= 4.5, rate
        r.set_speed(None)  # as fast as possible: well above real time for 4 finkens
        r.flush()
        start_sim = r.latest().time
        time.sleep(0.5)
        assert r.latest().time - start_sim > 1.0
    finally:
        r.stop()
    assert not r.running and r.error is None


def test_pause_stops_time_and_resume_continues():
    r = runner().start()
    try:
        assert wait_until(lambda: r.latest().time > 0.2)
        r.set_paused(True)
        r.flush()
        t = r.sim.time
        time.sleep(0.4)
        assert r.sim.time == t and r.latest().paused and r.latest().real_time_factor == 0.0
        r.add_finken()  # commands still work while paused
        assert r.flush() and r.latest().finken_count == 5 and r.sim.time == t
        r.toggle_pause()
        r.flush()
        assert wait_until(lambda: r.sim.time > t + 0.2)
        assert not r.latest().paused
    finally:
        r.stop()


def test_duration_ends_the_thread():
    r = runner(speed=None, duration=1.0).start()
    assert r.wait(20.0)
    assert r.sim.time == pytest.approx(1.0) and not r.latest().running


def test_reset_starts_again_and_keeps_tuned_parameters():
    r = runner(speed=None)
    r.set_parameter("pid.z.p", 7.0)
    r.add_finken()
    r.flush()
    r.start()
    assert wait_until(lambda: r.latest().time > 1.0)
    r.set_paused(True)
    r.reset()
    r.flush()
    r.stop()
    assert r.sim.time == 0.0 and r.sim.finken_count == 4 and r.latest().collisions == 0
    assert r.behaviour.config.pid.z.p == 7.0
    t, sse, mse = r.history()
    assert len(t) == 0


def test_slider_validation_rejects_bad_values_and_changes_nothing():
    r = runner()
    before = r.config
    with pytest.raises(FinkenError, match="greater than a"):
        r.set_parameter("attraction_repulsion.b", 1.0)  # b <= a = 1
    with pytest.raises(FinkenError, match="greater than a"):
        r.set_parameter("attraction_repulsion.a", 4.0)  # a >= b = 4
    for bad in (math.nan, math.inf, "2", None, True, [1.0]):
        with pytest.raises(FinkenError):
            r.set_parameter("attraction_repulsion.c", bad)
    with pytest.raises(FinkenError, match="range"):
        r.set_parameter("attraction_repulsion.c", 1e9)
    with pytest.raises(FinkenError, match="not a tunable"):
        r.set_parameter("height.value", 1.0)
    with pytest.raises(FinkenError, match="not a tunable"):
        r.set_parameter("__class__", 1.0)
    assert r.config is before
    r.flush()
    assert r.behaviour.config == before
    # A valid pair of moves in either order: b up first, then a past the old b.
    r.set_parameter("attraction_repulsion.b", 6.0)
    r.set_parameter("attraction_repulsion.a", 5.0)
    r.flush()
    ar = r.behaviour.config.attraction_repulsion
    assert (ar.a, ar.b) == (5.0, 6.0) and r.parameter("attraction_repulsion.a") == 5.0


def test_every_tunable_key_is_a_config_key_and_its_default_in_range():
    from finken.swarm.config import config_keys, prepare_config

    cfg = prepare_config()
    for key, (_label, low, high, _step) in TUNABLE.items():
        assert key in config_keys()
        value = cfg
        for part in key.split("."):
            value = getattr(value, part)
        assert low <= value <= high, key


def test_speed_validation():
    r = runner()
    for bad in (0, -1, math.nan, math.inf, "fast", True, 1e6):
        with pytest.raises(FinkenError):
            r.set_speed(bad)
    r.set_speed(2)
    r.set_speed(None)
    r.flush()
    assert r.speed is None
    with pytest.raises(FinkenError):
        r.set_paused("yes")


def test_states_and_collisions_are_tracked():
    # Two finkens placed nearly on top of each other collide at once.
    def factory():
        from finken.simulation import Simulation
        from finken.swarm.behaviour import SwarmBehaviour

        b = SwarmBehaviour()
        sim = Simulation(Scene(), seed=0, controller=b)
        sim.add_finken((0.0, 0.0, 2.4))
        sim.add_finken((0.2, 0.0, 2.4))
        sim.add_finken((3.0, 3.0, 2.4))
        return sim, b

    r = SimulationRunner(factory, speed=None, duration=3.0).start()
    seen_crash = False
    while r.running:
        s = r.latest()
        seen_crash |= bool(np.any(s.states[:2] == CRASHED))
        time.sleep(0.005)
    s = r.latest()
    assert seen_crash and s.collisions >= 1
    assert s.states.shape == (3,) and s.states[2] == STABLE  # the lone one hovers at height
    t, sse, mse = r.history()
    assert len(t) == 60 and np.all(np.diff(t) > 0)


def test_snapshot_arrays_are_private_copies():
    r = runner()
    s = r.latest()
    s.positions[:] = 0.0
    assert not np.allclose(r.sim.state.positions, 0.0)


def test_a_failing_step_hook_ends_the_thread_and_is_reported():
    def broken(sim, behaviour):
        raise RuntimeError("boom")

    r = runner(speed=None, on_step=broken).start()
    assert r.wait(10.0)
    assert isinstance(r.error, RuntimeError) and not r.latest().running


# ------------------------------------------------------------ the server-side guard
viser = pytest.importorskip("viser")


@pytest.fixture()
def view():
    from finken.viewer.server import LiveView

    v = LiveView(runner(), port=0)
    yield v
    v.stop()


def test_guard_accepts_only_known_values_in_range(view):
    from viser import _messages as m

    a = view._sliders["attraction_repulsion.a"]
    uuid = a._impl.uuid
    ok = m.GuiUpdateMessage(uuid, {"value": 1.5})
    assert view._check_update(ok) is None
    for bad in (
        m.GuiUpdateMessage(uuid, {"value": math.nan}),
        m.GuiUpdateMessage(uuid, {"value": 1e300}),
        m.GuiUpdateMessage(uuid, {"value": "1.5"}),
        m.GuiUpdateMessage(uuid, {"value": True}),
        m.GuiUpdateMessage(uuid, {"update_cb": []}),  # would silently drop our callbacks
        m.GuiUpdateMessage(uuid, {"value": 1.5, "props": None}),
        m.GuiUpdateMessage(uuid, ["value"]),
        m.GuiUpdateMessage("no-such-element", {"value": 1.0}),
        m.GuiUpdateMessage(12, {"value": 1.0}),
        m.GuiUpdateMessage(view._speed._impl.uuid, {"value": "warp 9"}),
        m.GuiUpdateMessage(view._add_button._impl.uuid, {"value": "click"}),
    ):
        assert view._check_update(bad) is not None, bad


def test_view_draws_one_batched_node_for_all_finkens(view):
    view.runner.add_finken()
    view.runner.flush()
    assert view.draw_once(force=True)
    handle = view._finkens
    assert handle.batched_positions.shape == (5, 3) and handle.batched_colors.shape == (5, 3)
    np.testing.assert_allclose(handle.batched_positions, view.runner.latest().positions, atol=1e-6)
    assert view.url.startswith("http://127.0.0.1:")


def test_replay_player_plays_seeks_and_derives_metrics(tmp_path):
    recording = pytest.importorskip("finken.recording")
    from finken.viewer.replay import ReplayPlayer

    r = runner(speed=None, duration=3.0)
    path = tmp_path / "run.parquet"
    rec = recording.Recorder(path, r.sim, config=r.behaviour.config, scene_name="swarm")
    sse = []
    r.on_step = lambda sim, behaviour: (rec.record(sim), sse.append(behaviour.sse()))
    r.start()
    assert r.wait(30)
    rec.close()
    player = ReplayPlayer(recording.load_recording(path), speed=None)
    assert player.latest().time == 0.0 and player.latest().finken_count == 4
    # SSE derived from frame k's readings is what the behaviour computed from them (in step k + 1).
    np.testing.assert_allclose(player._sse[:-1], sse, rtol=1e-9, atol=1e-12)
    player.seek(2.0)
    assert player.latest().time == pytest.approx(2.0)
    with pytest.raises(FinkenError):
        player.seek(math.nan)
    player.start()
    assert wait_until(lambda: player.latest().paused and player.latest().time == pytest.approx(3.0))
    player.stop()
