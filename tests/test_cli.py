"""The wbik command: real runs of the example configs, and clear errors for bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from wbik.resources import data_dir

CONFIGS = data_dir("configs")


def wbik(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "wbik", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


@pytest.mark.parametrize("config", sorted(p.name for p in CONFIGS.glob("*.yaml")))
def test_every_example_config_runs_and_reaches(tmp_path, config):
    out = tmp_path / "summary.json"
    res = wbik("run", str(CONFIGS / config), "--summary", str(out))
    assert res.returncode == 0, res.stderr
    s = json.loads(out.read_text())
    for key in ("robot", "nq", "nv", "ticks", "tasks", "limits", "solve_time_us"):
        assert key in s
    assert s["ticks"] == round(s["duration"] / s["dt"])
    assert s["limits"]["max_violation"] == 0.0
    assert s["solver_failures"] == 0
    times = s["solve_time_us"]
    assert times["median"] > 0 and times["p99"] >= times["median"]
    collision = s["collision"]
    if collision is not None:  # never closer than the safety distance (tolerance 1 mm)
        assert collision["min_distance"] >= collision["safety_distance"] - 1e-3
        assert f"collisions: {collision['pairs']} pairs" in res.stdout
    blocked = collision is not None and collision["ticks_active"] > 0.5 * s["ticks"]
    for name, task in s["tasks"].items():
        if "final_position_error" in task and task["max_error"] > 0.05 and not blocked:
            assert task["final_position_error"] < 0.1 * task["max_position_error"], name
    assert s["robot"] in res.stdout  # the summary table


def test_talos_reach_keeps_feet(tmp_path):
    out = tmp_path / "s.json"
    assert wbik("run", str(CONFIGS / "talos_reach.yaml"), "--summary", str(out),
                "--quiet").returncode == 0
    tasks = json.loads(out.read_text())["tasks"]
    for foot in ("left_foot", "right_foot"):
        assert tasks[foot]["max_position_error"] < 1e-4
    assert tasks["left_hand"]["final_position_error"] < 0.01


BAD = {
    "unknown_robot": ("robot: pandda\ntasks: [{type: posture}]\n", "robot", "panda"),
    "unknown_frame": ("robot: panda\ntasks:\n  - {type: frame, frame: panda_hnd}\n",
                      ":3: tasks[0]", "panda_hand"),
    "short_position": ("robot: ur5\ntasks:\n  - type: position\n    frame: tool0\n"
                       "    target: {position: [1, 2]}\n",
                       "tasks[0].target.position", "expected 3 numbers, got 2"),
    "negative_dt": ("robot: ur5\ndt: -0.1\ntasks: [{type: posture}]\n", ":2: dt", "greater than 0"),
    "syntax": ("robot: ur5\ntasks: [{type: posture}\n", "YAML syntax error", ""),
    "unknown_type": ("robot: ur5\ntasks:\n  - {type: frob}\n", "tasks[0]", "frame, position"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_configs_exit_2_with_a_located_message(tmp_path, case):
    text, where, hint = BAD[case]
    path = tmp_path / f"{case}.yaml"
    path.write_text(text)
    for command in ("run", "check"):
        res = wbik(command, str(path))
        assert res.returncode == 2, (case, res.stdout, res.stderr)
        assert str(path) in res.stderr and where in res.stderr and hint in res.stderr
        assert "Traceback" not in res.stderr


def test_robots_and_frames_commands():
    res = wbik("robots")
    assert res.returncode == 0 and "talos" in res.stdout and "solo12" in res.stdout
    res = wbik("frames", "panda")
    assert res.returncode == 0 and "panda_hand" in res.stdout and "panda_joint4" in res.stdout
    res = wbik("frames", "pandda")
    assert res.returncode == 2 and "panda" in res.stderr


def test_check_ok():
    res = wbik("check", str(CONFIGS / "panda_reach.yaml"))
    assert res.returncode == 0 and "ok" in res.stdout


def test_readme_python_example_runs():
    """The README's API example is real code: it runs and the hand gets near its target."""
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    code = readme.split("```python\n", 1)[1].split("```", 1)[0]
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    errors = eval(res.stdout.strip().splitlines()[-1])  # the printed dict of floats
    assert errors["position_error"] < 0.01


def test_ik_command_prints_joints_and_exit_codes():
    res = wbik("ik", "panda", "--frame", "panda_hand", "--position", "0.5", "0.1", "0.4",
               "--quat-wxyz", "0", "1", "0", "0", "--time-budget", "50")
    assert res.returncode == 0, res.stderr
    assert "panda_joint4" in res.stdout and "converged" in res.stdout
    res = wbik("ik", "ur5", "--frame", "tool0", "--position", "3", "0", "0", "--json")
    assert res.returncode == 3 and json.loads(res.stdout)["status"] == "not converged"
    res = wbik("ik", "ur5", "--frame", "tol0", "--position", "0.3", "0", "0.3")
    assert res.returncode == 2 and "tool0" in res.stderr
