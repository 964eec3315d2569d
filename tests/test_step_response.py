"""The step-response scenario: the swarm behaviour's PIDs driving finkens to set points."""

from __future__ import annotations

import re

import numpy as np
import pytest

from finken.episode import run_episode
from finken.errors import FinkenError
from finken.scenarios import load
from finken.scenarios.step import StepResponseScenario


def summary(seed=0, duration=20.0, **parameters):
    episode = run_episode(StepResponseScenario(parameters), seed, duration=duration)
    return episode, episode.summary()


def test_the_spec_gains_settle_without_overshoot_but_slowly():
    episode, s = summary(seed=1)
    assert load("step-response") is StepResponseScenario
    assert s["settled_position"] == 1 and s["settled_height"] == 1
    assert s["overshoot_position"] < 0.005 and s["overshoot_height"] < 0.005  # overdamped
    assert 3.0 < s["iae_position"] < 4.0 and 1.4 < s["iae_height"] < 2.0  # s, per metre of step
    assert 7.0 < s["settling_time_position"] < 10.0 and 3.0 < s["settling_time_height"] < 5.0
    assert s["finken_finken_collisions"] == s["landings"] == s["finken_wall_contacts"] == 0
    r = episode.scenario.responses(episode)
    assert r["position_progress"].shape == (400, 4)
    assert np.all(np.abs(r["position_progress"][-1] - 1) < 0.01) and np.all(np.abs(r["height_progress"][-1] - 1) < 0.01)


def test_a_stiff_undamped_position_pid_overshoots_and_more_damping_settles_faster():
    _, stiff = summary(seed=1, pid={"x": {"p": 8.0, "d": 0.5}, "y": {"p": 8.0, "d": 0.5}})
    assert stiff["overshoot_position"] > 0.2
    _, quick = summary(seed=1, pid={"x": {"p": 8.0, "d": 8.0}, "y": {"p": 8.0, "d": 8.0}})
    _, spec = summary(seed=1)
    assert quick["settling_time_position"] < spec["settling_time_position"] / 2
    assert quick["iae_position"] < spec["iae_position"] / 2


def test_set_points_come_from_the_seed():
    one = StepResponseScenario()
    one.build(3)
    again = StepResponseScenario()
    again.build(3)
    other = StepResponseScenario()
    other.build(4)
    assert np.array_equal(one._targets, again._targets)
    assert not np.array_equal(one._targets, other._targets)
    step = one._targets - one._starts
    reach = np.linalg.norm(step[:, :2], axis=1)
    assert np.all((reach >= 0.5) & (reach <= 2.0)) and np.all((np.abs(step[:, 2]) >= 0.2) & (np.abs(step[:, 2]) <= 0.6))


def test_bad_steps_are_refused():
    with pytest.raises(FinkenError, match=re.escape("step.height_max = 0.95")):
        StepResponseScenario(height={"value": 1.2}, step={"height_max": 0.95})
    with pytest.raises(FinkenError, match=re.escape("step.position_min = 2")):
        StepResponseScenario(step={"position_min": 2.0, "position_max": 1.0})
