"""examples/wall_follower.py: finkens go round the room along the walls, at the set distance, without touching.

Judged from the simulation's ground truth (positions, contacts), which the behaviour
never sees. A finken counts as on the wall from the first step its distance to the
nearest wall is within 0.2 m of the set 0.8 m; from then on its polar angle round the
room's centre (unwrapped) must only grow — counter-clockwise, the wall on its right —
and by at least one lap in 120 s. Margins come from measured runs (seeds 0–4, 4 finkens,
120 s): every finken reached the wall within 15.4 s and made 1.44–1.58 laps after it; the
polar angle never fell back by more than 0.031 rad; |distance to the nearest wall − 0.8 m|
had a median of 0.002–0.003 m and a 95th percentile of 0.08–0.10 m (the corners); the
closest approach to a wall was 0.58 m and between finkens 0.53 m (centre to centre, after
take-off); no finken–finken or finken–wall contact, no landing; height within 0.03 m of
1.5 m after 20 s. The negative control, the same controller with speed 0, hovers at its
start spot: no laps at all, never nearer than 2.2 m to the wall distance.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np
import pytest

from finken import scenarios
from finken.cli import main
from finken.episode import Episode
from finken.errors import FinkenError

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "wall_follower.py"
SEEDS = (0, 1, 2, 3)
FINKENS = 4
DURATION = 120.0
ON_WALL = 0.2  # m from the set distance: the finken has reached the wall


@functools.cache
def scenario_class():
    return scenarios.load(str(EXAMPLE))


def fly(seed: int, duration: float = DURATION, add_at: float | None = None, **parameters) -> dict:
    """One flight: the positions at every step (ground truth), the episode and the scenario."""
    positions: list[np.ndarray] = []

    def sample(episode: Episode) -> None:
        positions.append(episode.sim.state.positions.copy())

    scenario = scenario_class()(finkens=FINKENS, **parameters)
    episode = Episode(scenario, seed, duration=duration, after_step=sample)
    add_step = None if add_at is None else int(round(add_at / episode.sim.control_dt))
    while not episode.finished:
        episode.step()
        if episode.steps == add_step:
            episode.add_finken()  # as SPACE in the live view
    if add_at is not None:  # rows of the later finken: pad the steps before it existed
        n = episode.sim.finken_count
        positions = [np.vstack([p, np.full((n - len(p), 3), np.nan)]) for p in positions]
    return {"positions": np.array(positions), "episode": episode, "scenario": scenario}


@functools.cache
def flight(seed: int) -> dict:
    return fly(seed)


@functools.cache
def hover(seed: int) -> dict:
    return fly(seed, **{"wall.speed": 0.0})


def judge(positions: np.ndarray, distance: float, half_extent: np.ndarray) -> dict:
    """Laps, monotonicity and wall distance of every finken from the step it first reached the wall."""
    wall = np.min(half_extent - np.abs(positions[:, :, :2]), axis=2)  # (steps, n) to the nearest wall
    error = np.abs(wall - distance)
    angle = np.arctan2(positions[:, :, 1], positions[:, :, 0])
    laps, drops, errors, reached = [], [], [], []
    for k in range(positions.shape[1]):  # the test's own bookkeeping, not the controller's
        on = np.flatnonzero(error[:, k] < ON_WALL)
        if len(on) == 0:
            laps.append(0.0)
            reached.append(np.inf)
            continue
        a = np.unwrap(angle[on[0] :, k])
        laps.append((a[-1] - a[0]) / (2 * np.pi))
        drops.append(float(np.max(np.maximum.accumulate(a) - a)))
        errors.append(error[on[0] :, k])
        reached.append(on[0])
    errors = np.concatenate(errors) if errors else None
    return {
        "laps": np.array(laps),
        "drop": max(drops, default=0.0),
        "median": float(np.median(errors)) if errors is not None else np.inf,
        "p95": float(np.percentile(errors, 95)) if errors is not None else np.inf,
        "closest_wall": float(np.min(wall[np.isfinite(wall)])),
        "reached_step": np.array(reached),
        "min_error": float(np.nanmin(error)),
    }


def judged(result: dict) -> dict:
    scenario, sim = result["scenario"], result["episode"].sim
    return judge(result["positions"], scenario.parameters.wall.distance, sim.scene.inner_half_extent)


@pytest.mark.parametrize("seed", SEEDS)
def test_every_finken_goes_round_the_room_lap_after_lap(seed):
    j = judged(flight(seed))
    dt = flight(seed)["episode"].sim.control_dt
    assert np.all(j["reached_step"] * dt < 20.0), j["reached_step"]  # measured ≤ 15.4 s
    assert j["laps"].min() >= 1.2, j["laps"]  # measured 1.44–1.58: at least one full lap each
    assert j["drop"] < 0.1, j["drop"]  # counter-clockwise only; measured ≤ 0.031 rad back


@pytest.mark.parametrize("seed", SEEDS)
def test_the_finkens_hold_the_wall_distance(seed):
    j = judged(flight(seed))
    assert j["median"] < 0.05, j  # the brief's bar is 0.15 m; measured 0.002–0.003 m
    assert j["p95"] < 0.2, j  # measured 0.08–0.10 m: only the corners
    assert j["closest_wall"] > 0.4, j  # measured ≥ 0.58 m (the collision radius is 0.13 m)


@pytest.mark.parametrize("seed", SEEDS)
def test_no_contacts_and_a_gap_between_finkens(seed):
    episode = flight(seed)["episode"]
    assert episode.contacts.collisions == 0
    assert episode.contacts.wall_contacts == 0
    assert episode.contacts.landings == 0
    log = episode.log
    assert np.min(log["nn_distance_min_m"][log["time_s"] > 2.0]) > 0.4  # measured ≥ 0.53 m
    z = flight(seed)["positions"][:, :, 2][log["time_s"] > 20.0]
    assert np.max(np.abs(z - 1.5)) < 0.1  # the bottom sonar holds 1.5 m; measured ≤ 0.03 m


@pytest.mark.parametrize("seed", SEEDS)
def test_the_scenario_metrics_agree_with_the_positions(seed):
    result = flight(seed)
    j, log = judged(result), result["episode"].log
    assert log["laps_min"][-1] == pytest.approx(j["laps"].min(), abs=0.02)
    assert log["laps_mean"][-1] == pytest.approx(j["laps"].mean(), abs=0.02)
    summary = result["episode"].summary()
    assert summary["laps_min"] == log["laps_min"][-1]
    assert summary["wall_error_median"] < 0.05


@pytest.mark.parametrize("seed", SEEDS[:2])
def test_negative_control_hovering_finkens_make_no_laps(seed):
    j = judged(hover(seed))
    assert np.all(np.abs(j["laps"]) < 0.01), j["laps"]  # they never reach the wall
    assert j["min_error"] > 1.5  # measured ≥ 2.2 m: far from the wall distance the whole time
    assert j["laps"].min() < 1.2 <= judged(flight(seed))["laps"].min()  # the same bar fails


def test_a_finken_added_while_running_joins_the_round():
    result = fly(0, duration=80.0, add_at=20.0)
    assert result["episode"].sim.finken_count == FINKENS + 1
    j = judge(result["positions"][400:], 0.8, result["episode"].sim.scene.inner_half_extent)
    assert j["laps"][-1] > 0.5, j["laps"]  # the newcomer (placed by the original rule) goes round too
    assert j["drop"] < 0.1
    assert result["episode"].contacts.collisions == 0


class Blind:
    """A simulation as the controller may see it: positions and the readings' ground truth spoiled."""

    def __init__(self, sim) -> None:
        self._sim = sim

    def __getattr__(self, name: str):
        return getattr(self._sim, name)

    @property
    def state(self):
        state = self._sim.state
        return dataclasses.replace(state, positions=np.full_like(state.positions, np.nan))

    def sense(self):
        readings = self._sim.sense()
        return dataclasses.replace(readings, kind=np.zeros_like(readings.kind), hit_id=-np.ones_like(readings.hit_id))


def test_the_controller_needs_no_positions_nor_ground_truth():
    """Flown blind to positions, hit kinds and ids, every finken flies exactly the same path."""

    def path(blind: bool) -> np.ndarray:
        episode = Episode(scenario_class()(finkens=FINKENS), 3, duration=30.0)
        controller = episode.controller
        if blind:
            episode.sim.controller = lambda sim: controller(Blind(sim))
        return episode.run().sim.state.positions

    np.testing.assert_array_equal(path(blind=False), path(blind=True))


def test_parameters_sliders_and_the_distance_rule():
    cls = scenario_class()
    assert cls.name == "wall-follower"
    scenario = cls()
    assert {"wall.distance", "wall.speed", "wall.gap", "wall.distance_gain", "pid.z.p"} <= set(scenario.sliders())
    tuned, _warnings = scenario.with_parameter("wall.speed", 1.0)
    assert tuned.wall.speed == 1.0 and scenario.parameters.wall.speed == 0.8
    assert scenario.parameters.height.value == 1.5
    with pytest.raises(FinkenError, match=r"wall\.distance"):
        cls({"wall.distance": 1.3})  # beyond 0.8 × the 1.5 m height the cones mistake wall for floor


def test_finken_run_headless_through_the_cli(tmp_path, capsys):
    out = tmp_path / "out"
    args = ["run", str(EXAMPLE), "--headless", "--duration", "3", "--seed", "2", "--out", str(out), "--quiet"]
    assert main(args + ["--finkens", "3", "--wall-distance", "0.7", "--speed", "0.6"]) == 0
    assert (out / "timeseries.csv").is_file() and (out / "laps.png").is_file()
    header = (out / "timeseries.csv").read_text().splitlines()[0]
    assert "laps_mean" in header and "wall_error_median_m" in header
    assert "timeseries.csv" in capsys.readouterr().out
