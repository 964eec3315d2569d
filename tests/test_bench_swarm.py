"""``finken bench swarm``: its workloads do what they say (their speed is the benchmark's, not a test's)."""

import numpy as np

from finken.bench.core import hovering_simulation
from finken.bench.swarm import flown_commands, measure, mujoco_stages
from finken.swarm.behaviour import SwarmBehaviour


def test_the_recorded_commands_fly_the_flying_swarm_bit_for_bit():
    steps = 120
    flying = hovering_simulation(4)
    flying.controller = SwarmBehaviour()
    flying.step(steps)
    replayed = hovering_simulation(4)
    for commands in flown_commands(4, steps):
        replayed.set_command_rows(commands)
        replayed.step()
    assert np.array_equal(replayed.world.qpos, flying.world.qpos)
    assert np.array_equal(replayed.world.qvel, flying.world.qvel)
    moved = np.linalg.norm(flying.state.positions - hovering_simulation(4).state.positions, axis=1)
    assert moved.min() > 0.01  # it flew: the core on the flight is not the hover


def test_measure_reports_the_ratios_against_the_hover_and_the_flight():
    row = measure(4, steps=20, repeats=1)
    ms = {key: row[key]["ms_per_control_step"] for key in ("core_full_stack", "core_on_the_flight")}
    assert all(value > 0 for value in ms.values())
    for key in ("episode_to_core", "flight_to_hover", "episode_to_core_on_the_flight", "flying_swarm_to_core"):
        assert row[key] > 0


def test_mujoco_stages_are_timed_on_the_hover_and_on_the_flight():
    stages = mujoco_stages(4, steps=40, calls=20)
    assert set(stages) == {"hover", "flight"}
    for figures in stages.values():
        assert set(figures) == {"mj_step", "mj_fwdPosition", "mj_fwdVelocity"}
        assert all(value > 0 for value in figures.values())
