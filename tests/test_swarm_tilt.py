"""The tilt-compensated floor rule: exact geometry, and the vectorized behaviour equals the reference."""

import math

import numpy as np
import pytest

from finken import Scene, Simulation
from finken.frames import SENSOR_AXES_BODY, quat_from_euler, rotation_from_quat
from finken.sensors.models import MB1232
from finken.sensors.proximity import ProximitySensors
from finken.swarm import new_finken, prepare_config
from finken.swarm.behaviour import SwarmBehaviour
from finken.swarm.tilt import floor_distance, side_down_cosines, tilt_compensated_height


def test_compensated_height_and_side_angles_match_the_rotation():
    rng = np.random.default_rng(3)
    pitch, roll, yaw = rng.uniform(-15, 15, 200), rng.uniform(-15, 15, 200), rng.uniform(-180, 180, 200)
    R = rotation_from_quat(quat_from_euler(pitch, roll, yaw))
    for k in range(200):
        down_z = (R[k] @ SENSOR_AXES_BODY[4])[2]
        bottom = 2.0 / -down_z  # the ray from 2 m above the floor
        assert tilt_compensated_height(bottom, pitch[k], roll[k]) == pytest.approx(2.0, abs=1e-12)
        for s, cosine in enumerate(side_down_cosines(pitch[k], roll[k])):
            assert cosine == pytest.approx(-(R[k] @ SENSOR_AXES_BODY[s])[2], abs=1e-12)


def test_floor_distance_equals_the_exact_cone_sensor():
    """The rule's prediction is what an exact 90° (and 30°) cone reads of the floor, at any attitude."""
    rng = np.random.default_rng(5)
    for half in (45.0, 15.0):
        sensors = ProximitySensors(np.zeros((0, 3)), np.zeros((0, 3)), 0.13, half_angle_deg=half, side_range=50.0)
        pitch, roll, yaw = rng.uniform(-20, 20, 300), rng.uniform(-20, 20, 300), rng.uniform(-180, 180, 300)
        heights = rng.uniform(0.5, 3.0, 300)
        quats = quat_from_euler(pitch, roll, yaw)
        for k in range(300):  # one finken at a time: the others would be in its cones
            reading = sensors.sense([[0.0, 0.0, heights[k]]], quaternions=quats[k : k + 1]).distance[0]
            for s, cosine in enumerate(side_down_cosines(pitch[k], roll[k])):
                predicted = floor_distance(heights[k], cosine, half)
                if predicted > 50.0:
                    assert np.isnan(reading[s])
                else:
                    assert predicted == pytest.approx(reading[s], rel=1e-9)


def test_the_spec_formula_is_within_a_quarter_percent_of_the_exact_height():
    for p, r in ((10.0, 10.0), (15.0, 15.0)):
        exact = math.cos(math.radians(p)) * math.cos(math.radians(r))
        spec = 1 / math.sqrt(1 + math.tan(math.radians(p)) ** 2 + math.tan(math.radians(r)) ** 2)
        assert 0 < spec / exact - 1 < 0.0023


class PerFinken:
    def __init__(self, config):
        self.config, self.finkens = config, {}

    def __call__(self, sim):
        for finken_id in sim.ids:
            finken_id = int(finken_id)
            if finken_id not in self.finkens:
                suffix = "" if finken_id == 0 else str(finken_id - 1)
                self.finkens[finken_id] = new_finken(sim, suffix=suffix, config=self.config)
            self.finkens[finken_id].actuate()


@pytest.mark.parametrize(
    ("models", "options"),
    [
        (None, {"floor_detection.tilt_compensation": True}),
        (MB1232, {"floor_detection.tilt_compensation": True, "floor_detection.cone_half_angle": 15.0}),
        (MB1232, {"readings.max_distance": 3.0}),
    ],
)
def test_vectorized_and_per_finken_paths_agree_with_the_options(models, options):
    config = prepare_config(options)
    scene = Scene() if models is None else Scene(sensors=models)
    sims = []
    for controller in (SwarmBehaviour(config), PerFinken(config)):
        sim = Simulation(scene, seed=4, controller=controller)
        for _ in range(6):
            x, y, _ = sim.placement_position()
            sim.add_finken((x, y, 2.4))
        sims.append(sim)
    a, b = sims
    for k in range(200):
        a.step()
        b.step()
        assert a.commands.tobytes() == b.commands.tobytes(), f"step {k}"


def test_tilt_compensation_off_is_the_spec_rule_bit_for_bit():
    a = Simulation(Scene(), seed=2, controller=SwarmBehaviour())
    b = Simulation(Scene(), seed=2, controller=SwarmBehaviour(prepare_config({"floor_detection.cone_half_angle": 45})))
    for sim in (a, b):
        for _ in range(5):
            sim.add_finken()
        sim.step(100)
    assert a.state.positions.tobytes() == b.state.positions.tobytes()
