"""The room as data: defaults, parameters, TOML, and clear errors."""

import numpy as np
import pytest

from finken import FinkenError
from finken.scene import Scene


def test_default_scene_is_the_original_swarm_room():
    scene = Scene()
    lo, hi = scene.wall_boxes()
    centres = (lo + hi) / 2
    np.testing.assert_allclose(centres[:2, 0], [-7.45, 7.45])
    np.testing.assert_allclose(centres[2:, 1], [-7.375, 7.375])
    assert np.all(hi[:, 2] == 2.4) and np.all(lo[:, 2] == 0.0)
    assert scene.floor_size == (15.0, 15.0)
    assert scene.finkens == ()


def test_walls_close_the_corners():
    lo, hi = Scene(room_size=(4.0, 6.0)).wall_boxes()
    # The x-walls span the whole outer length in y; the y-walls fit between them.
    assert lo[0, 1] == pytest.approx(-3.05) and hi[0, 1] == pytest.approx(3.05)
    assert lo[2, 0] == pytest.approx(hi[0, 0]) and hi[2, 0] == pytest.approx(lo[1, 0])


def test_room_parameters_and_grown_floor():
    scene = Scene(room_size=(30.0, 20.0), wall_height=3.0)
    assert scene.floor_size == (30.1, 20.1) or scene.floor_size == pytest.approx((30.1, 20.1))
    assert scene.wall_boxes()[1][:, 2].max() == 3.0


def test_scene_from_toml(tmp_path):
    path = tmp_path / "room.toml"
    path.write_text("room_size = [10.0, 8.0]\nwall_height = 2.0\n[[finkens]]\nposition = [1.0, 2.0, 1.5]\nyaw = 30\n")
    scene = Scene.from_toml(path)
    assert scene.room_size == (10.0, 8.0) and scene.wall_height == 2.0
    assert scene.finkens[0].position == (1.0, 2.0, 1.5) and scene.finkens[0].yaw == 30.0


@pytest.mark.parametrize(
    "text, message",
    [
        ("room_size = [-1.0, 5.0]", "room_size"),
        ("room_size = [nan, 5.0]", "finite"),
        ("wall_height = 0", "wall_height"),
        ("roomsize = [5, 5]", "unknown scene key 'roomsize'"),
        ("[[finkens]]\nposition = [1, 2]", "3 numbers"),
        ("[[finkens]]\nposition = [1, 2, 1]\ncolour = 3", "finkens[0].colour"),
        ("room_size = [5, 5", "not valid TOML"),
    ],
)
def test_bad_scene_files_name_the_problem(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(FinkenError, match=message.replace("[", r"\[").replace("]", r"\]")):
        Scene.from_toml(path)


def test_missing_scene_file_is_a_clear_error(tmp_path):
    with pytest.raises(FinkenError, match="does not exist"):
        Scene.from_toml(tmp_path / "nope.toml")


@pytest.mark.parametrize("position", [(7.5, 0.0, 1.0), (0.0, -7.36, 1.0), (0.0, 0.0, -1.0), (0.0, 0.0, float("nan"))])
def test_positions_outside_the_room_or_inside_a_wall_are_refused(position):
    with pytest.raises(FinkenError, match="position"):
        Scene().check_position(position, radius=0.13)


@pytest.mark.parametrize("position", [(7.5, 0.0, 1.0), (0.0, -7.36, 1.0), (0.0, 0.0, -1.0), (0.0, 0.0, float("nan"))])
def test_an_array_of_positions_is_refused_with_the_first_bad_rows_message(position):
    scene = Scene()
    with pytest.raises(FinkenError) as one:
        scene.check_position(position, radius=0.13)
    rows = np.array([(0.0, 0.0, 1.0), position, (1.0, 1.0, 1.0), (9.0, 0.0, 1.0)])
    with pytest.raises(FinkenError) as at_once:
        scene.check_positions(rows, radius=0.13)
    assert str(at_once.value) == str(one.value)
    good = np.array([(0.0, 0.0, 1.0), (1.0, -2.0, 0.13)])
    assert np.array_equal(scene.check_positions(good, radius=0.13), good)
    with pytest.raises(FinkenError, match=r"shape \(2, 2\)"):
        scene.check_positions(np.zeros((2, 2)), radius=0.13)
