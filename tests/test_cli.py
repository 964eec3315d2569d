"""The command line: summaries, JSON, and bad input without tracebacks."""

import json
import subprocess
import sys

import pytest

from finken.cli import main


def finken(*args):
    return subprocess.run([sys.executable, "-m", "finken.cli", *args], capture_output=True, text=True, timeout=600)


def test_run_headless_prints_a_summary():
    result = finken("run", "--headless", "--duration", "2", "--finkens", "4")
    assert result.returncode == 0, result.stderr
    assert "4 finkens" in result.stdout and "real time" in result.stdout


@pytest.mark.parametrize(
    "args, message",
    [
        (["run", "--headless", "--duration", "-1"], "must be a positive number"),
        (["run", "--headless", "--seed", "x"], "seed 'x' is not an integer"),
        (["run", "--headless", "--scene", "/nonexistent/room.toml"], "does not exist"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, message):
    result = finken(*args)
    assert result.returncode == 2
    assert message in result.stderr
    assert "Traceback" not in result.stderr


def test_bad_scene_values_exit_2(tmp_path):
    path = tmp_path / "room.toml"
    path.write_text("room_size = [-3, 4]\n")
    result = finken("run", "--headless", "--scene", str(path))
    assert result.returncode == 2 and "room_size" in result.stderr and "Traceback" not in result.stderr


def test_bench_core_prints_json(capsys):
    assert main(["bench", "core", "--finkens", "4", "--quick"]) == 0
    data = json.loads(capsys.readouterr().out)
    (result,) = data["results"]
    assert result["finkens"] == 4 and result["full_stack"]["real_time_factor"] > 0
