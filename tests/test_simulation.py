"""The Simulation API: finkens come and go without disturbing others; runs repeat bit for bit."""

import numpy as np
import pytest

from finken import FinkenError
from finken.scene import Scene
from finken.simulation import PLACEMENT_CLEARANCE, Simulation


def hovering(seed=0, count=4):
    sim = Simulation(Scene(), seed=seed)
    for _ in range(count):
        sim.add_finken()
    sim.set_commands(throttle=50, pitch=np.linspace(-3, 3, count), yaw=np.linspace(0, 40, count))
    return sim


def snapshot(sim):
    s = sim.state
    return {k: getattr(s, k).copy() for k in ("positions", "velocities", "angular_velocities", "quaternions")}


def test_api_shapes_and_names():
    sim = hovering(count=3)
    sim.step(3)
    assert sim.finken_count == 3 and list(sim.ids) == [0, 1, 2]
    assert sim.time == pytest.approx(0.15)
    r = sim.sense()
    for name in ("front", "back", "left", "right", "bottom"):
        assert getattr(r, name).shape == (3,)
    assert r.kind.shape == r.hit_id.shape == (3, 5)
    s = sim.state
    assert s.positions.shape == (3, 3) and s.orientation.shape == (3, 3)
    assert [sim.name_of(i) for i in sim.ids] == ["SimFinken", "SimFinken#0", "SimFinken#1"]


def test_per_finken_readings_use_none_for_nothing_detected():
    sim = Simulation(Scene(), seed=0)
    sim.add_finken((0.0, 0.0, 2.4))
    sim.set_commands(throttle=50)
    sim.step()
    view = sim.sense().of(0)
    assert view.front is None and view.back is None  # nothing within 3 m in the middle of the room
    assert view.bottom == pytest.approx(2.4, abs=0.01)
    assert sim.sense().hits_of(0)["bottom"] == ("floor", -1)


def test_same_seed_and_inputs_give_bit_identical_trajectories():
    runs = []
    for _ in range(2):
        sim = hovering(seed=7)
        trajectory = []
        for k in range(60):
            if k == 20:
                sim.add_finken()
            if k == 40:
                sim.remove_finken(1)
            sim.step()
            trajectory.append(np.concatenate([sim.state.positions.ravel(), sim.sense().distances.ravel()]))
        runs.append(np.concatenate(trajectory))
    assert runs[0].tobytes() == runs[1].tobytes()


def test_different_seeds_place_finkens_differently():
    a, b = hovering(seed=1), hovering(seed=2)
    assert not np.array_equal(a.state.positions, b.state.positions)


@pytest.mark.parametrize("count_before", [3, 4, 6])  # 4 fills the first pool exactly: a rebuild
def test_adding_a_finken_leaves_every_other_state_bit_for_bit(count_before):
    sim = hovering(count=count_before)
    sim.step(10)
    before = snapshot(sim)
    capacity = sim.world.capacity
    sim.add_finken()
    after = snapshot(sim)
    for key, value in before.items():
        assert after[key][:count_before].tobytes() == value.tobytes(), key
    assert sim.finken_count == count_before + 1
    if count_before == 4:
        assert sim.world.capacity > capacity  # the model really was rebuilt


def test_removing_a_finken_leaves_every_other_state_bit_for_bit():
    sim = hovering(count=5)
    sim.step(10)
    before = snapshot(sim)
    sim.remove_finken(2)
    after = snapshot(sim)
    keep = [0, 1, 3, 4]
    for key, value in before.items():
        assert after[key].tobytes() == value[keep].tobytes(), key
    assert list(sim.ids) == [0, 1, 3, 4]
    sim.step(5)  # and the rest fly on
    assert sim.finken_count == 4
    with pytest.raises(FinkenError, match="no finken with id 2"):
        sim.remove_finken(2)


def test_a_removed_finken_is_gone_from_the_world():
    sim = Simulation(Scene(), seed=0)
    sim.add_finken((0.0, 0.0, 2.4))
    sim.add_finken((1.0, 0.0, 2.4))  # in front of nobody: behind finken 0 (back is +x)
    sim.set_commands(throttle=50)
    sim.step()
    assert sim.sense().hits_of(0)["back"] == ("finken", 1)
    sim.remove_finken(1)
    sim.step()
    assert sim.sense().of(0).back is None


def test_original_placement_rule():
    sim = Simulation(Scene(), seed=5)
    for _ in range(40):
        sim.add_finken()
    p = sim.state.positions
    assert np.all(p[:, 2] == 2.5)
    assert np.all(np.abs(p[:, :2]) <= 4) and np.all(p[:, :2] == np.round(p[:, :2]))
    d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(len(p)) * 9
    assert d.min() >= PLACEMENT_CLEARANCE
    again = Simulation(Scene(), seed=5)
    for _ in range(40):
        again.add_finken()
    assert np.array_equal(again.state.positions, p)


def test_placement_rule_says_when_the_spots_run_out():
    sim = Simulation(Scene(), seed=0)
    for _ in range(81):
        sim.add_finken()
    with pytest.raises(FinkenError, match="no free spot"):
        sim.add_finken()


def test_ten_thousand_finkens():
    # The original scene crashed with a stack overflow when too many were added.
    scene = Scene.for_finkens(10_000)
    sim = Simulation(scene, seed=0)
    sim.add_finken((0.0, 0.0, 2.4))
    sim.step()
    side = int(np.ceil(np.sqrt(9_999)))
    xs = np.linspace(-95, 95, side)
    grid = np.array(np.meshgrid(xs, xs)).reshape(2, -1).T[:9_999]
    grid = grid[np.linalg.norm(grid, axis=1) > 1.0][:9_999]
    sim.add_finkens(np.column_stack([grid, np.full(len(grid), 2.4)]))
    sim.set_commands(throttle=50)
    sim.step(2)
    assert sim.finken_count == 1 + len(grid) >= 9_990
    assert np.all(np.isfinite(sim.sense().bottom))


@pytest.mark.parametrize("seed", [1.5, "3", None, True])
def test_seed_must_be_an_integer(seed):
    with pytest.raises(FinkenError, match="seed"):
        Simulation(Scene(), seed=seed)


def test_bad_commands_are_refused():
    sim = hovering(count=2)
    with pytest.raises(FinkenError, match="throttle"):
        sim.set_commands(throttle=120)
    with pytest.raises(FinkenError, match="shape"):
        sim.set_commands(pitch=[1.0, 2.0, 3.0])
    with pytest.raises(FinkenError, match="finite"):
        sim.set_commands(roll=float("nan"))


def test_control_and_physics_steps_are_configurable():
    sim = Simulation(Scene(), control_dt=0.02, physics_dt=0.002)
    assert sim.substeps == 10
    sim.add_finken((0, 0, 1))
    sim.step(5)
    assert sim.time == pytest.approx(0.1)
    with pytest.raises(FinkenError, match="whole multiple"):
        Simulation(Scene(), control_dt=0.05, physics_dt=0.003)


def test_simulated_time_goes_on_when_the_first_finken_joins_an_empty_room():
    sim = Simulation(Scene(), seed=0)
    sim.step(20)
    assert sim.time == pytest.approx(1.0)
    sim.add_finken((0.0, 0.0, 1.0))  # the pool of slots is built now
    assert sim.time == pytest.approx(1.0)
    sim.step()
    assert sim.time == pytest.approx(1.05)


def test_state_and_readings_are_complete_and_share_a_read_only_id_array():
    from dataclasses import fields

    from finken.simulation import Readings, State

    sim = hovering(count=3)
    sim.step()
    state, readings = sim.state, sim.sense()
    assert set(vars(state)) == {f.name for f in fields(State)}
    assert set(vars(readings)) == {f.name for f in fields(Readings)}
    assert state.ids is readings.ids and not state.ids.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        state.ids[0] = 7
    ids = sim.ids
    ids[0] = 7  # a copy
    assert sim.ids[0] == 0 and sim.state is state  # computed once per step
    sim.step()
    assert sim.state is not state and state.positions.tobytes() != sim.state.positions.tobytes()


def test_command_rows_set_all_four_at_once_and_nan_keeps_a_command():
    sim, reference = hovering(count=3), hovering(count=3)
    rows = np.array([[1.0, 2.0, np.nan, 55.0], [-1.0, np.nan, 30.0, 45.0], [0.5, 0.0, -20.0, np.nan]])
    sim.set_command_rows(rows)
    before = reference.commands
    reference.set_commands(pitch=rows[:, 0], roll=[2.0, 0.0, 0.0], yaw=[before[0, 2], 30.0, -20.0])
    reference.set_commands(throttle=[55.0, 45.0, before[2, 3]])
    assert sim.commands.tobytes() == reference.commands.tobytes()
    with pytest.raises(FinkenError, match=r"throttle must be within 0–100 %, got 40\.0–101\.0"):
        sim.set_command_rows([[0, 0, 0, 40.0], [0, 0, 0, 101.0], [0, 0, 0, np.nan]])
    with pytest.raises(FinkenError, match="yaw commands must be finite"):
        sim.set_command_rows([[0, 0, np.inf, 40.0]] * 3)
    with pytest.raises(FinkenError, match=r"shape \(2, 4\); expected \(3, 4\)"):
        sim.set_command_rows(np.zeros((2, 4)))
    assert sim.commands.tobytes() == reference.commands.tobytes()  # a refused call writes nothing
