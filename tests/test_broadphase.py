"""Leaving far-apart finkens out of MuJoCo's collision detection changes nothing, bit for bit."""

import mujoco
import numpy as np
import pytest

from finken import FinkenError, broadphase
from finken.bench.core import grid_positions, hovering_simulation
from finken.metrics import ContactTracker
from finken.scene import Scene
from finken.simulation import Simulation


def tumbling(cull: bool, steps: int = 200, seed: int = 1):
    """36 finkens in a 5 m room, new random commands every second: they hit each other, the walls and the floor."""
    sim = Simulation(Scene(room_size=(5.0, 5.0)), seed=seed)
    sim.world.cull = cull
    rng = np.random.default_rng(seed)
    xy = np.array(np.meshgrid(np.linspace(-2, 2, 6), np.linspace(-2, 2, 6))).reshape(2, -1).T
    sim.add_finkens(np.column_stack([xy, rng.uniform(0.5, 2.0, len(xy))]))
    tracker = ContactTracker(sim.airframe.collision_radius)
    frames, left_out = [], []
    for k in range(steps):
        if k % 20 == 0:
            n = sim.finken_count
            commands = {"pitch": rng.uniform(-12, 12, n), "roll": rng.uniform(-12, 12, n)}
            commands["throttle"] = rng.uniform(35, 62, n)
        if k == 100:  # finkens come and go mid-flight
            sim.remove_finken(7)
            sim.add_finken((0.0, 0.0, 1.0))
            commands = {name: np.append(np.delete(values, 6), values[0]) for name, values in commands.items()}
        sim.set_commands(**commands)
        sim.step()
        left_out.append(sim.world.active_count - sim.world.colliding)
        state = sim.state
        tracker.update(sim.contacts(), state.ids, state.positions)
        data = sim.world.data
        frames.append(
            data.qpos.tobytes() + data.qvel.tobytes() + data.qacc_warmstart.tobytes() + data.contact.pos.tobytes()
        )
    return frames, tracker, np.array(left_out)


def test_collisions_walls_and_landings_are_the_same_bit_for_bit():
    reference, contacts, _ = tumbling(cull=False)
    culled, culled_contacts, left_out = tumbling(cull=True)
    assert contacts.collisions > 10 and contacts.wall_contacts > 10 and contacts.landings > 10
    assert (culled_contacts.collisions, culled_contacts.wall_contacts, culled_contacts.landings) == (
        contacts.collisions,
        contacts.wall_contacts,
        contacts.landings,
    )
    assert left_out.max() > 20 and left_out.min() < left_out.max()  # the filter does work, and varies
    assert culled == reference


def test_a_hovering_grid_leaves_everyone_out_and_flies_the_same():
    culled, reference = hovering_simulation(400), hovering_simulation(400)
    reference.world.cull = False
    for sim in (culled, reference):
        sim.set_commands(pitch=np.linspace(-3, 3, 400))
        sim.step(20)
    assert culled.world.colliding == 0 and reference.world.colliding == 0
    assert culled.world.data.qpos.tobytes() == reference.world.data.qpos.tobytes()
    assert culled.sense().distances.tobytes() == reference.sense().distances.tobytes()


def test_finkens_near_the_floor_walls_or_each_other_stay_in():
    scene = Scene(room_size=(10.0, 10.0))
    sim = Simulation(scene, seed=0)
    inner = scene.inner_half_extent[0]
    sim.add_finkens(
        [
            (0.0, 0.0, 2.0),  # alone: out
            (3.0, 3.0, 0.135),  # 5 mm above the floor: in
            (inner - 0.135, 0.0, 1.0),  # 5 mm from a wall: in
            (-3.0, -3.0, 1.5),  # two close together: in
            (-3.0, -2.73, 1.5),  # 1 cm apart
            (-3.0, 3.0, scene.wall_height + 5.0),  # high above the room: out
        ]
    )
    sim.set_commands(throttle=50)
    sim.step(2)  # (a world's first step is taken with everyone in: a restarted clock cannot be told from it)
    on = sim.world.model.body_contype[1 : sim.finken_count + 1].astype(bool)
    assert on.tolist() == [False, True, True, True, True, False]


def test_the_reach_bounds_a_free_finkens_motion():
    """A finken touching nothing moves by less than its reach (minus the slack) in one step."""
    sim = Simulation(Scene.for_finkens(50), seed=0)
    sim.add_finkens(grid_positions(sim.scene, 50, height=8.0))
    rng = np.random.default_rng(3)
    world = sim.world
    world.qvel[:50] = rng.normal(0, 3, (50, 6))
    world.qvel[:10, :3] = 0.0  # these move by exactly the thrust's part of their reach
    sim.set_commands(pitch=rng.uniform(-40, 40, 50), roll=rng.uniform(-40, 40, 50), throttle=rng.uniform(0, 100, 50))
    sim.attitude.apply(world.qpos, world.qvel, sim._commands, world.active, world.qfrc)
    params = world._params(sim.substeps)
    _, start, reach, _, *_ = broadphase._prepare(
        world.qpos, world.qvel, world.qfrc, world.active, params, world._walls[2]
    )
    mujoco.mj_step(world.model, world.data, nstep=sim.substeps)
    moved = np.linalg.norm(world.qpos[:50, :3] - start, axis=1)
    assert np.all(moved <= reach - broadphase.SLACK + 1e-12)
    assert np.allclose(moved[:10], reach[:10] - broadphase.SLACK, rtol=1e-9)  # and it is tight


def test_a_reset_by_mujoco_mid_step_is_stepped_again_with_everyone_in(capfd, tmp_path, monkeypatch):
    """MuJoCo resets an unstable state inside mj_step; then every finken must be in, as without the filter.

    The step then raises (issue 11: a reset world is never handed on silently), with
    the same world either way.
    """
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warning to MUJOCO_LOG.TXT here
    worlds = []
    for cull in (True, False):
        sim = hovering_simulation(30)
        sim.world.cull = cull
        sim.step(2)
        sim.world.qvel[5, 3:] = 1e12  # blows up within the step
        with pytest.raises(FinkenError, match="the physics diverged"):
            sim.step(3)
        worlds.append(sim.world.data)
    assert worlds[0].qpos.tobytes() == worlds[1].qpos.tobytes()
    assert worlds[0].time == worlds[1].time
    assert "unstable" in capfd.readouterr().err


@pytest.mark.parametrize("count", [4, 1000])
def test_the_filter_leaves_parked_slots_alone(count):
    sim = hovering_simulation(count)
    sim.remove_finken(1)
    sim.step(2)
    slot = 1
    assert (
        sim.world.model.body_contype[slot + 1] == 0 and sim.world.model.geom_contype[sim.world.geom_of_slot[slot]] == 0
    )
    assert not sim.world.active[slot]
