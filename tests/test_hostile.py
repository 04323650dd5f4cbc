"""Hostile input, case by case: every value, file and call that once got through (or crashed)
is an exit-2 message naming the file, line and key (the CLI) or a short ``WbikError`` (the
API), in well under a second, with bounded memory, and never a traceback.

Each case states its exit code (CLI) and the text its message must contain. In-process
(click's CliRunner, direct calls): the corpus runs in a few seconds.
"""

from __future__ import annotations

import json
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner

import wbik
from wbik.cli import json_safe, main
from wbik.config import build_setup, load_setup, read_config
from wbik.errors import ConfigError, WbikError
from wbik.resources import data_dir

PLANAR3_URDF = data_dir("robots") / "planar3.urdf"
TASKS = "tasks: [{type: posture}]\n"
MAX_MESSAGE = 1500  # characters: a message quotes, it never copies


def check(tmp_path, text: str | bytes, name: str = "case.yaml", command: str = "check",
          extra: tuple = ()):
    """Run ``wbik COMMAND FILE`` in-process on the text written to a file: the result."""
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    args = [command, str(path), *extra] + (["--quiet"] if command == "run" else [])
    res = CliRunner().invoke(main, args)
    return path, res


def assert_exit(res, code: int, expected: list[str], path: Path | None = None):
    assert res.exception is None or isinstance(res.exception, SystemExit), (
        f"a traceback: {res.exception!r}")
    assert res.exit_code == code, (res.exit_code, res.output)
    err = res.stderr
    assert "Traceback" not in err and len(err) < MAX_MESSAGE, err[:3000]
    if path is not None:
        assert str(path) in err, err
    for text in expected:
        if text.startswith(":"):  # a line number: file:LINE:
            text = f"{path}{text}"
        assert text in err, (text, err)


# ---- bad values in a task-stack file --------------------------------------------------------
# (id, YAML, expected texts): `wbik check` exits 2 before loading any robot.

def _values(key_path: str, make, bad: dict) -> list:
    return [(f"{key_path}={name}", make(value), [f"{key_path}: {message}"])
            for name, (value, message) in bad.items()]


FINITE = {"inf": (".inf", "expected a finite number, got inf"),
          "-inf": ("-.inf", "expected a finite number, got -inf"),
          "nan": (".nan", "expected a finite number, got nan"),
          "bool": ("true", "expected a number, got the boolean true"),
          "string": ("'0.5'", "input should be a valid number, not the string '0.5'"),
          "subnormal": ("1.0e-320", "got 1e-320, a subnormal number"),
          "huge": ("1.0e+300", "expected a number of magnitude at most 1e+09, got 1e+300"),
          "big_int": ("12345678901234567890", "expected a number of magnitude at most 1e+09, "
                      "got 12345678901234567890")}
SOME = {k: FINITE[k] for k in ("inf", "nan", "bool", "string", "subnormal", "huge")}


def _task(field: str, value: str, kind: str = "posture", more: str = "") -> str:
    return f"robot: ur5\ntasks:\n  - {{type: {kind}, {more}{field}: {value}}}\n"


def _motion(field: str, value: str, motion: str = "circle") -> str:
    base = {"circle": "radius: 0.1, period: 1.0", "interpolate": "duration: 1.0",
            "online": "max_velocity: 1, max_acceleration: 1, max_jerk: 1"}[motion]
    fields = dict(item.split(": ") for item in base.split(", "))
    fields[field] = value
    inner = ", ".join(f"{k}: {v}" for k, v in fields.items())
    return (f"robot: ur5\ntasks:\n  - type: position\n    frame: tool0\n"
            f"    motion: {{type: {motion}, {inner}}}\n")


VALUE_CASES = [
    *_values("dt", lambda v: f"robot: ur5\ndt: {v}\n{TASKS}", FINITE),
    *_values("duration", lambda v: f"robot: ur5\nduration: {v}\n{TASKS}", FINITE),
    *_values("tasks[0].gain", lambda v: _task("gain", v), SOME),
    *_values("tasks[0].weight", lambda v: _task("weight", v), SOME),
    *_values("tasks[0].margin", lambda v: _task("margin", v, "joint_limits"), SOME),
    *_values("tasks[0].motion.radius", lambda v: _motion("radius", v), SOME),
    *_values("tasks[0].motion.period", lambda v: _motion("period", v), SOME),
    *_values("tasks[0].motion.duration", lambda v: _motion("duration", v, "interpolate"),
             SOME),
    *_values("tasks[0].motion.max_velocity", lambda v: _motion("max_velocity", v, "online"),
             {k: SOME[k] for k in ("inf", "nan", "bool", "huge")}),
    *_values("tasks[0].target.rotation_vector[0]", lambda v: _task(
        "target", f"{{rotation_vector: [{v}, 0, 0]}}", "frame", "frame: tool0, "), SOME),
    *_values("tasks[0].target.position[2]", lambda v: _task(
        "target", f"{{position: [0, 0, {v}]}}", "position", "frame: tool0, "), SOME),
    *_values("tasks[0].target.quat_wxyz[0]", lambda v: _task(
        "target", f"{{quat_wxyz: [{v}, 0, 0, 0]}}", "frame", "frame: tool0, "),
        {k: SOME[k] for k in ("inf", "nan", "bool", "string")}),
    *_values("constraints.velocity_limits.scale", lambda v: (
        f"robot: ur5\nconstraints: {{velocity_limits: {{scale: {v}}}}}\n{TASKS}"), SOME),
    *_values("constraints.joint_limits.margin", lambda v: (
        f"robot: ur5\nconstraints: {{joint_limits: {{margin: {v}}}}}\n{TASKS}"),
        {k: SOME[k] for k in ("inf", "nan", "bool")}),
    *_values("solver.regularization", lambda v: f"robot: ur5\nsolver: {{regularization: {v}}}"
             f"\n{TASKS}", {k: SOME[k] for k in ("inf", "nan", "bool")}),
    *_values("solver.damping", lambda v: f"robot: ur5\nsolver: {{damping: {v}}}\n{TASKS}",
             {k: SOME[k] for k in ("inf", "nan", "huge")}),
    *_values("collisions.safety_distance", lambda v: (
        f"robot: ur5\ncollisions: {{safety_distance: {v}}}\n{TASKS}"),
        {k: SOME[k] for k in ("inf", "nan", "bool")}),
    *_values("collisions.obstacles[0].radius", lambda v: (
        f"robot: ur5\ncollisions: {{obstacles: [{{name: b, type: sphere, radius: {v}}}]}}\n"
        f"{TASKS}"), {k: SOME[k] for k in ("inf", "nan", "subnormal")}),
    *_values("initial.joints.elbow_joint", lambda v: (
        f"robot: ur5\ninitial: {{joints: {{elbow_joint: {v}}}}}\n{TASKS}"),
        {k: SOME[k] for k in ("inf", "nan", "bool", "huge")}),
    *_values("contacts[0].phases[0].end", lambda v: (
        f"robot: ur5\ncontacts: [{{frame: tool0, phases: [{{end: {v}}}]}}]\n{TASKS}"),
        {k: SOME[k] for k in ("inf", "nan", "bool")}),
    *_values("joint_interpolation.duration", lambda v: (
        f"robot: ur5\njoint_interpolation: {{duration: {v}}}\n{TASKS}"),
        {k: SOME[k] for k in ("inf", "nan")}),
    ("priority=fraction", _task("priority", "1.5"),
     ["tasks[0].priority: input should be a valid integer, got a number with a fractional"]),
    ("priority=negative", _task("priority", "-1"),
     ["tasks[0].priority: input should be greater than or equal to 0"]),
    ("priority=bool", _task("priority", "true"),
     ["tasks[0].priority: expected an integer, got the boolean true"]),
    ("priority=string", _task("priority", "'1'"),
     ["tasks[0].priority: input should be a valid integer, not the string '1'"]),
    ("priority=huge", _task("priority", "10000000"),
     ["tasks[0].priority: input should be less than or equal to 1000000"]),
    ("relative=1", _task("target", "{relative: 1, position: [0, 0, 0]}", "position",
                         "frame: tool0, "),
     ["tasks[0].target.relative: input should be a valid boolean"]),
    ("feedforward=string", _task("motion", "{type: interpolate, duration: 1, feedforward: "
                                 "'yes'}", "position", "frame: tool0, "),
     ["tasks[0].motion.feedforward: input should be a valid boolean"]),
    ("floating_base=0", "robot: {urdf: x.urdf, floating_base: 0}\n" + TASKS,
     ["robot.floating_base: input should be a valid boolean"]),
    ("dt=list", f"robot: ur5\ndt: [0.1]\n{TASKS}", ["dt: input should be a valid number"]),
    ("dt=null", f"robot: ur5\ndt: null\n{TASKS}", ["dt: input should be a valid number"]),
    ("dt=date", f"robot: ur5\ndt: 2001-01-01\n{TASKS}", ["dt: input should be a valid number"]),
    ("dt=below_a_microsecond", f"robot: ur5\ndt: 1.0e-9\n{TASKS}",
     [":2: dt: expected at least 1e-06 s, got 1e-09"]),
    ("duration=shorter_than_a_tick", f"robot: ur5\ndt: 0.01\nduration: 0.001\n{TASKS}",
     [":3: duration: duration 0.001 s is shorter than half a tick"]),
    ("duration=too_many_ticks", f"robot: ur5\ndt: 1.0e-6\nduration: 100\n{TASKS}",
     [":3: duration: duration 100 s in ticks of dt 1e-06 s is 1e+08 ticks, more than 1000000"]),
    ("dt=big_int_digits", f"robot: ur5\ndt: 1{'0' * 5000}\n{TASKS}",
     ["a value cannot be read"]),
    ("mobile_base.max_velocity=inf", "robot: {name: tiago, mobile_base: {max_velocity: .inf}}\n"
     + TASKS, ["robot.mobile_base.max_velocity: expected one finite number > 0 or three"]),
    ("mobile_base.weight=huge", "robot: {name: tiago, mobile_base: {weight: [1, 1, 1.0e+12]}}"
     "\n" + TASKS, ["robot.mobile_base.weight[2]: expected a number of magnitude at most"]),
    ("online.max_jerk=list_of_bools", _motion("max_jerk", "[true, true, true]", "online"),
     ["tasks[0].motion.max_jerk", "boolean true"]),
    ("waypoint.duration=zero", "robot: ur5\ntasks:\n  - type: position\n    frame: tool0\n"
     "    motion: {type: waypoints, waypoints: [{position: [0, 0, 0], duration: 0}]}\n",
     ["tasks[0].motion.waypoints[0].duration: input should be greater than 0"]),
    ("coupling coefficient=nan", "robot: ur5\ntasks:\n  - {type: joint_coupling, joints: "
     "{elbow_joint: .nan}}\n", ["tasks[0].joints.elbow_joint: expected a finite number"]),
    ("rank_tolerance=bool", f"robot: ur5\nsolver: {{rank_tolerance: true}}\n{TASKS}",
     ["solver.rank_tolerance: expected a number, got the boolean true"]),
]


@pytest.mark.parametrize("case", VALUE_CASES, ids=[c[0] for c in VALUE_CASES])
def test_bad_values_exit_2_naming_the_key(tmp_path, case):
    _, text, expected = case
    path, res = check(tmp_path, text)
    assert_exit(res, 2, expected, path)


# ---- hostile files --------------------------------------------------------------------------

def _bomb(levels: int = 9, width: int = 9) -> str:
    lines = ["robot: ur5", "a0: &a0 [" + ", ".join(["x"] * width) + "]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]")
    return "\n".join(lines + [f"tasks: [{{type: posture, weight: *a{levels - 1}}}]"]) + "\n"


FILE_CASES = [  # (id, bytes or text, expected texts)
    ("duplicate top-level key", f"robot: ur5\nrobot: panda\n{TASKS}",
     [":2: robot: duplicate key 'robot' (first at line 1)"]),
    ("duplicate frame moves a task", "robot: ur5\ntasks:\n  - type: frame\n    frame: tool0\n"
     "    frame: wrist_1_link\n", [":5: tasks[0].frame: duplicate key 'frame' (first at line 4)"]),
    ("duplicate key in a flow mapping", "robot: ur5\ntasks: [{type: posture, weight: 1, "
     "weight: 2}]\n", [":2: tasks[0].weight: duplicate key 'weight'"]),
    ("duplicate target key", "robot: ur5\ntasks:\n  - type: position\n    frame: tool0\n"
     "    target:\n      position: [0, 0, 0]\n      position: [1, 1, 1]\n",
     [":7: tasks[0].target.position: duplicate key"]),
    ("duplicate motion key", "robot: ur5\ntasks:\n  - type: position\n    frame: tool0\n"
     "    motion:\n      type: circle\n      radius: 0.1\n      radius: 0.2\n      period: 1\n",
     [":8: tasks[0].motion.radius: duplicate key"]),
    ("duplicate joint in initial", "robot: ur5\ninitial:\n  joints:\n    elbow_joint: 0.1\n"
     "    elbow_joint: 0.2\n" + TASKS, [":5: initial.joints.elbow_joint: duplicate key"]),
    ("alias bomb", _bomb(), [":7: aliases expand the file to more than 100000 values"]),
    ("small alias bomb", _bomb(6, 10), ["aliases expand the file to more than 100000 values"]),
    ("recursive alias", "robot: ur5\ntasks: &t [{type: posture, weight: *t}]\n",
     [":2: an alias refers to a node that contains it"]),
    ("undefined alias", f"robot: *nowhere\n{TASKS}", [":1: YAML syntax error: found undefined "
                                                      "alias 'nowhere'"]),
    ("alias chain nests too deep", "a0: &a0 [[[[[[[[[[1]]]]]]]]]]\n" + "".join(
        f"a{i}: &a{i} [[[[[[[[[[*a{i - 1}]]]]]]]]]]\n" for i in range(1, 8)) + "robot: ur5\n"
     + TASKS, ["aliases nest the file deeper than 64 levels"]),
    ("600 nested lists", "robot: ur5\n" + TASKS + "initial: " + "[" * 600 + "]" * 600 + "\n",
     [":3: initial[0][0][0][0][0][0][0]: nested deeper than 64 levels"]),
    ("600 nested mappings", "robot: ur5\n" + TASKS + "initial: " + "{a: " * 600 + "1"
     + "}" * 600 + "\n", [":3: initial.a.a.a.a.a.a.a: nested deeper than 64 levels"]),
    ("100000 unclosed brackets", "robot: ur5\n" + TASKS + "x: " + "[" * 100000 + "\n",
     ["nested deeper than 64 levels"]),
    ("10001 values", "robot: ur5\n" + TASKS + "x: [" + "1, " * 10001 + "]\n",
     [":3: x[", "]: the file holds more than 10000 values"]),
    ("more than 1 MiB", "robot: ur5\n" + TASKS + "# " + "x" * (1 << 20) + "\n",
     ["the file is larger than 1 MiB"]),
    ("UTF-16 LE with BOM", ("robot: ur5\n" + TASKS).encode("utf-16"),
     ["the file is UTF-16 text; wbik reads UTF-8: save it as UTF-8"]),
    ("UTF-16 BE with BOM", b"\xfe\xff" + ("robot: ur5\n" + TASKS).encode("utf-16-be"),
     ["the file is UTF-16 text"]),
    ("UTF-16 without BOM", ("robot: ur5\n" + TASKS).encode("utf-16-le"),
     [":1: the file holds NUL bytes"]),
    ("UTF-32", ("robot: ur5\n" + TASKS).encode("utf-32"), ["the file is UTF-32 text"]),
    ("Latin-1", "robot: ur5\n# café\n".encode("latin-1") + TASKS.encode(),
     [":2: the file is not UTF-8 text (byte 0xe9, say Latin-1): save it as UTF-8"]),
    ("invalid UTF-8 continuation", b"robot: ur5\n" + TASKS.encode() + b"name: \xc3\x28\n",
     [":3: the file is not UTF-8 text (byte 0xc3"]),
    ("overlong UTF-8", b"robot: ur5\n" + TASKS.encode() + b"x: \xc0\xaf\n",
     [":3: the file is not UTF-8 text"]),
    ("NUL byte", b"robot: ur5\n" + TASKS.encode() + b"\x00\n", [":3: the file holds NUL bytes"]),
    ("control character", b"robot: ur5\x07\n" + TASKS.encode(),
     [":1: YAML syntax error: character '\\x07' is not allowed in YAML"]),
    ("binary garbage", bytes(range(1, 256)) * 4, ["not UTF-8 text"]),
    ("two documents", f"robot: ur5\n{TASKS}---\nrobot: panda\n{TASKS}",
     [":3: YAML syntax error: expected a single document in the stream, but found another"]),
    ("empty file", "", ["expected a mapping of keys (robot, tasks, dt, ...) at the top"]),
    ("only a comment", "# nothing\n", ["expected a mapping of keys"]),
    ("a top-level list", "- robot: ur5\n", ["expected a mapping of keys"]),
    ("a top-level string", "robot\n", ["expected a mapping of keys"]),
    ("tab indentation", "robot: ur5\ntasks:\n\t- {type: posture}\n", [":3: YAML syntax error"]),
    ("python tag", "robot: !!python/object/apply:os.system ['true']\n" + TASKS,
     [":1: YAML syntax error: could not determine a constructor"]),
    ("python name tag", "robot: !!python/name:os.system\n" + TASKS,
     ["YAML syntax error: could not determine a constructor"]),
    ("unhashable key", "robot: ur5\n? [a, b]\n: 1\n" + TASKS,
     ["YAML syntax error: while constructing a mapping, found unhashable key"]),
    ("binary dt", f"robot: ur5\ndt: !!binary AAAA\n{TASKS}",
     ["dt: input should be a valid number"]),
    ("a set as tasks", "robot: ur5\ntasks: !!set {a, b}\n",
     ["tasks[0]: input should be a valid dictionary"]),
    ("integer key", f"robot: ur5\n1: x\n{TASKS}", ["keys should be strings (got 1)"]),
    ("null key", f"robot: ur5\n~: x\n{TASKS}", ["keys should be strings (got None)"]),
    ("a 2000-character key", f"robot: ur5\n{'k' * 2000}: 1\n{TASKS}",
     [":2: YAML syntax error: while scanning a simple key, could not find expected ':'"]),
    ("a 1000-character key", f"robot: ur5\n{'k' * 1000}: 1\n{TASKS}",
     [":2: kkkkkkkkkk", "... (1000 characters): unknown key"]),
    ("a 100000-character task type", "robot: ur5\ntasks: [{type: " + "p" * 100000 + "}]\n",
     ["tasks[0]: unknown task type 'ppppp", "characters); valid types: frame"]),
    ("a 100000-character number string", f"robot: ur5\ndt: '{'9' * 100000}'\n{TASKS}",
     ["dt: input should be a valid number, not the string '9999", "(100002 characters)"]),
]


@pytest.mark.parametrize("case", FILE_CASES, ids=[c[0] for c in FILE_CASES])
def test_hostile_files_are_short_exit_2_messages_fast(tmp_path, case):
    _, text, expected = case
    start = time.perf_counter()
    path, res = check(tmp_path, text)
    elapsed = time.perf_counter() - start
    assert_exit(res, 2, expected, path)
    assert elapsed < 1.0, elapsed  # (was 17 s and 2.4 GB for a 545-byte alias bomb)


@pytest.mark.parametrize("name", ["alias bomb", "small alias bomb", "600 nested lists",
                                  "more than 1 MiB", "recursive alias"])
def test_hostile_files_take_bounded_memory(name):
    text = next(c[1] for c in FILE_CASES if c[0] == name)
    tracemalloc.start()
    with pytest.raises(ConfigError) as info:
        read_config("hostile.yaml", text)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 64e6, peak  # the file itself is at most 1 MiB
    assert len(str(info.value)) < 300


def test_reading_from_a_device_is_bounded():
    res = CliRunner().invoke(main, ["check", "/dev/zero"])
    assert_exit(res, 2, ["/dev/zero: the file is larger than 1 MiB"])


def test_a_folder_or_a_missing_file(tmp_path):
    assert_exit(CliRunner().invoke(main, ["check", str(tmp_path / "none.yaml")]), 2,
                ["none.yaml: cannot read: No such file or directory"])


def test_yaml_12_floats_and_merge_keys_are_read_as_meant():
    cfg, _ = read_config("x.yaml", "robot: ur5\ndt: 1e-3\nduration: 2E+0\ntasks:\n"
                                   "  - &b {type: posture, weight: 1.0e3}\n"
                                   "  - {<<: *b, name: second, gain: 5e-1}\n")
    assert cfg.dt == 1e-3 and cfg.duration == 2.0
    assert cfg.tasks[1].weight == 1000.0 and cfg.tasks[1].gain == 0.5


# ---- robots given by name, URDFs and SRDFs --------------------------------------------------

ROBOT_CASES = [
    ("parent folder", "robot: ../configs/panda_reach\n",
     [":1: robot: '../configs/panda_reach' is not a robot name"]),
    ("absolute path", "robot: /etc/passwd\n", ["robot: '/etc/passwd' is not a robot name"]),
    ("folder in a name", "robot: robots/ur5\n", ["is not a robot name"]),
    ("dot-dot in a name", "robot: ur5..x\n", ["is not a robot name"]),
    ("hidden name", "robot: .ur5\n", ["is not a robot name"]),
    ("a space", "robot: 'ur 5'\n", ["is not a robot name"]),
    ("backslash", "robot: '..\\\\ur5'\n", ["is not a robot name"]),
    ("empty name", "robot: ''\n", ["is not a robot name"]),
    ("a 300-character name", f"robot: {'u' * 300}\n", ["is not a robot name"]),
    ("name of a mapping", "robot: {name: ../configs/panda_reach}\n",
     ["robot.name: '../configs/panda_reach' is not a robot name"]),
    ("a YAML file as a name", "robot: robots/ur5.yaml\n", ["is not a robot name"]),
    ("robot number", "robot: 5\n", ["robot: input should be a valid string"]),
    ("unknown robot", "robot: pnada\n", [":1: robot: unknown robot 'pnada': did you mean 'panda'"]),
    ("URDF not found", "robot: missing.urdf\n", ["robot: URDF file not found: missing.urdf"]),
    ("URDF mapping not found", "robot: {urdf: missing.urdf}\n", ["URDF file not found"]),
]


@pytest.mark.parametrize("case", ROBOT_CASES, ids=[c[0] for c in ROBOT_CASES])
def test_robot_names_are_plain_names(tmp_path, case):
    _, text, expected = case
    path, res = check(tmp_path, text + TASKS)
    assert_exit(res, 2, expected, path)


SRDF_CASES = [  # (id, SRDF text or None for a missing file, expected)
    ("missing SRDF", None, ["robot: SRDF file not found"]),
    ("truncated SRDF", '<robot name="planar3"><group name=', ["robot: cannot read the SRDF"]),
    ("garbage SRDF", "not xml at all", ["robot: cannot read the SRDF"]),
    ("SRDF that is a folder", "DIR", ["robot: SRDF file not found"]),
    ("URDF as garbage", "URDF", ["robot: cannot load URDF"]),
]


@pytest.mark.parametrize("case", SRDF_CASES, ids=[c[0] for c in SRDF_CASES])
def test_missing_or_malformed_srdf_and_urdf(tmp_path, case):
    _, srdf, expected = case
    urdf, srdf_path = PLANAR3_URDF, tmp_path / "robot.srdf"
    if srdf == "DIR":
        srdf_path = tmp_path
    elif srdf == "URDF":
        urdf = tmp_path / "bad.urdf"
        urdf.write_text("<robot name='x'><link name=")
    elif srdf is not None:
        srdf_path.write_text(srdf)
    start = time.perf_counter()
    path, res = check(tmp_path, f"robot: {{urdf: {urdf}, srdf: {srdf_path}}}\n{TASKS}")
    assert_exit(res, 2, expected, path)
    assert time.perf_counter() - start < 1.0


# ---- the command line's options -------------------------------------------------------------

IK = ["ik", "ur5", "--frame", "tool0"]
OPTION_CASES = [  # (id, arguments, expected exit code, expected texts)
    ("ik NaN position", IK + ["--position", "nan", "0", "0"], 2,
     ["--position must be finite, of magnitude at most 1e9, got nan 0.0 0.0"]),
    ("ik infinite position", IK + ["--position", "0", "inf", "0"], 2,
     ["--position must be finite"]),
    ("ik -inf position", IK + ["--position", "0", "0", "-inf"], 2, ["--position must be finite"]),
    ("ik huge position", IK + ["--position", "1e300", "0", "0"], 2, ["magnitude at most 1e9"]),
    ("ik NaN quaternion", IK + ["--position", "0.3", "0", "0.3", "--quat-wxyz", "nan", "0", "0",
                                "1"], 2, ["--quat-wxyz must be finite"]),
    ("ik zero quaternion", IK + ["--position", "0.3", "0", "0.3", "--quat-wxyz", "0", "0", "0",
                                 "0"], 2, ["--quat-wxyz must not be all zero"]),
    ("ik negative seed", IK + ["--position", "0.3", "0", "0.3", "--seed", "-1"], 2,
     ["--seed must be >= 0, got -1"]),
    ("ik NaN time budget", IK + ["--position", "0.3", "0", "0.3", "--time-budget", "nan"], 2,
     ["--time-budget must be finite"]),
    ("ik infinite time budget", IK + ["--position", "0.3", "0", "0.3", "--time-budget", "inf"],
     2, ["--time-budget must be finite"]),
    ("ik NaN safety distance", IK + ["--position", "0.3", "0", "0.3", "--safety-distance",
                                     "nan"], 2, ["--safety-distance must be finite"]),
    ("ik robot path", ["ik", "../configs/x", "--frame", "tool0", "--position", "0", "0", "0"], 2,
     ["not a plain name"]),
    ("frames NaN safety distance", ["frames", "ur5", "--collisions", "--safety-distance", "nan"],
     2, ["--safety-distance must be finite"]),
    ("srdf negative seed", ["srdf", "ur5", "--out", "/tmp/x.srdf", "--seed", "-3"], 2,
     ["--seed must be >= 0, got -3"]),
]


@pytest.mark.parametrize("case", OPTION_CASES, ids=[c[0] for c in OPTION_CASES])
def test_bad_options(case):
    _, args, code, expected = case
    assert_exit(CliRunner().invoke(main, args), code, expected)


RUN_OPTIONS = [  # (id, options, expected texts): `wbik run` refuses them before the run
    ("--dt nan", ["--dt", "nan"], ["--dt must be finite"]),
    ("--dt inf", ["--dt", "inf"], ["--dt must be finite"]),
    ("--duration inf", ["--duration", "inf"], ["--duration must be finite"]),
    ("--duration nan", ["--duration", "nan"], ["--duration must be finite"]),
    ("--max-acceleration inf", ["--max-acceleration", "inf"], ["--max-acceleration must be"]),
    ("--speed nan", ["--speed", "nan"], ["--speed must be finite"]),
    ("--dt below a microsecond", ["--dt", "1e-9"], ["--dt must be >= 1e-06, got 1e-09"]),
    ("--dt gives no tick", ["--dt", "5"], ["--dt: duration 0.01 s is shorter than half a tick"]),
    ("--duration gives too many ticks", ["--duration", "1e6"],
     ["--duration: duration 1e+06 s in ticks of dt 0.005 s is 2e+08 ticks"]),
]


@pytest.mark.parametrize("case", RUN_OPTIONS, ids=[c[0] for c in RUN_OPTIONS])
def test_bad_run_options(tmp_path, case):
    _, options, expected = case
    _, res = check(tmp_path, f"robot: planar3\nduration: 0.01\n{TASKS}", command="run",
                   extra=tuple(options))
    assert_exit(res, 2, expected)


# ---- the Python API -------------------------------------------------------------------------

@pytest.fixture(scope="module")
def ur5():
    return wbik.load_robot("ur5")


@pytest.fixture(scope="module")
def others():
    return {"panda": wbik.load_robot("panda"), "planar3": wbik.load_robot("planar3")}


def _frame(r):
    return wbik.FrameTask(r, "tool0")


def _scaled(k):
    m = np.eye(4)
    m[:3, :3] *= k
    return m


def _sheared():
    m = np.eye(4)
    m[0, 1] = 0.5
    return m


def _last_row():
    m = np.eye(4)
    m[3] = [0.1, 0, 0, 1]
    return m


def _stack(r, *tasks):
    return wbik.Stack(r.nv, list(tasks) or [wbik.PostureTask(r)],
                      [wbik.ConfigurationLimit(r), wbik.VelocityLimit(r)])


API_CASES = [  # (id, call(robot, others), expected text of the WbikError)
    # Configuration
    ("q of the wrong length", lambda r, o: wbik.Configuration(r, np.zeros(3)), "q has 3 values"),
    ("q as a string", lambda r, o: wbik.Configuration(r, "abc"), "q must be 6 numbers"),
    ("q ragged", lambda r, o: wbik.Configuration(r, [[1, 2], [3]]), "q must be 6 numbers"),
    ("q with NaN", lambda r, o: wbik.Configuration(r, [np.nan] * 6), "NaN or infinite"),
    ("q with None", lambda r, o: wbik.Configuration(r, [None] * 6), "NaN or infinite"),
    ("a robot name as the robot", lambda r, o: wbik.Configuration("ur5"), "needs a wbik.Robot"),
    ("update with a short q", lambda r, o: wbik.Configuration(r).update(np.zeros(2)),
     "q has 2 values"),
    ("integrate a NaN step", lambda r, o: wbik.Configuration(r).integrate(np.full(6, np.nan)),
     "the step v must be finite"),
    ("integrate an infinite step", lambda r, o: wbik.Configuration(r).integrate(
        np.array([np.inf, 0, 0, 0, 0, 0])), "the step v must be finite"),
    ("integrate a short step", lambda r, o: wbik.Configuration(r).integrate(np.zeros(3)),
     "the step v must be 6 numbers, got 3"),
    ("integrate a string", lambda r, o: wbik.Configuration(r).integrate("x"),
     "the step v must be numbers"),
    ("integrate a list of bools", lambda r, o: wbik.Configuration(r).integrate([True] * 6),
     "the step v must be numbers"),
    ("integrate with NaN dt", lambda r, o: wbik.Configuration(r).integrate(np.zeros(6), np.nan),
     "integrate's dt must be finite"),
    ("integrate with a string dt", lambda r, o: wbik.Configuration(r).integrate(np.zeros(6),
                                                                                "1"),
     "integrate's dt must be a number"),
    ("integrate to infinity", lambda r, o: wbik.Configuration(r).integrate(np.full(6, 1e300),
                                                                           1e9),
     "the step v must be finite"),
    # task parameters
    ("weight of the wrong size", lambda r, o: wbik.FrameTask(r, "tool0", [1, 2]),
     "position_weight must be a number or 3 numbers, got 2"),
    ("weight as a string", lambda r, o: wbik.FrameTask(r, "tool0", "a"),
     "position_weight must be a number"),
    ("weight negative", lambda r, o: wbik.PostureTask(r, weight=-1), "weight must be >= 0"),
    ("weight NaN", lambda r, o: wbik.ComTask(r, weight=np.nan), "weight must be finite"),
    ("weight huge", lambda r, o: wbik.ComTask(r, weight=1e300), "magnitude at most 1e+09"),
    ("weight a boolean", lambda r, o: wbik.PostureTask(r, weight=True), "weight must be a number"),
    ("weights as booleans", lambda r, o: wbik.PostureTask(r, weight=[True] * 6),
     "weight must be numbers"),
    ("posture weight of the wrong size", lambda r, o: wbik.PostureTask(r, weight=[1, 2]),
     "must be a number or 6 numbers, got 2"),
    ("damping weight of the wrong size", lambda r, o: wbik.DampingTask(r, weight=[1, 2]),
     "must be a number or 6 numbers, got 2"),
    ("gain NaN", lambda r, o: wbik.FrameTask(r, "tool0", gain=np.nan), "gain must be finite"),
    ("gain zero", lambda r, o: wbik.FrameTask(r, "tool0", gain=0), "gain must be in (0, 1]"),
    ("gain above one", lambda r, o: wbik.PositionTask(r, "tool0", gain=1.5), "in (0, 1]"),
    ("gain a string", lambda r, o: wbik.FrameTask(r, "tool0", gain="x"), "gain must be a number"),
    ("priority fractional", lambda r, o: wbik.FrameTask(r, "tool0", priority=1.5),
     "priority must be an integer, got 1.5"),
    ("priority negative", lambda r, o: wbik.FrameTask(r, "tool0", priority=-1),
     "priority must be in [0, 1e+09], got -1"),
    ("priority a boolean", lambda r, o: wbik.PostureTask(r, priority=True),
     "priority must be an integer, got True"),
    ("priority a string", lambda r, o: wbik.PostureTask(r, priority="1"),
     "priority must be an integer"),
    ("task name a number", lambda r, o: wbik.PostureTask(r, name=5), "a task name must be"),
    ("task name empty", lambda r, o: wbik.ComTask(r, name=""), "a task name must be"),
    ("frame a number", lambda r, o: wbik.FrameTask(r, 5), "unknown frame 5"),
    ("frame 100000 characters", lambda r, o: wbik.FrameTask(r, "x" * 100000),
     "(100002 characters)"),
    ("robot a string", lambda r, o: wbik.FrameTask("ur5", "tool0"), "needs a wbik.Robot"),
    ("offset of 2 numbers", lambda r, o: wbik.PositionTask(r, "tool0", [0, 0]),
     "offset must be 3 finite numbers"),
    ("offset NaN", lambda r, o: wbik.PositionTask(r, "tool0", [0, np.nan, 0]),
     "offset must be finite numbers"),
    # float64 arrays (a moving target's per-tick path, checked on plain floats)
    ("CoM target NaN array", lambda r, o: wbik.ComTask(r).set_target(np.array([0, np.nan, 0.0])),
     "CoM target must be finite numbers"),
    ("position target inf array", lambda r, o: wbik.PositionTask(r, "tool0").set_target(
        np.array([0, 0, -np.inf])), "target position must be finite numbers"),
    ("frame target position huge", lambda r, o: _frame(r).set_target_position(
        np.array([2e9, 0, 0])), "target position must be finite numbers"),
    ("orientation target huge array", lambda r, o: wbik.OrientationTask(r, "tool0").set_target(
        np.full((3, 3), 2e9)), "finite numbers of magnitude"),
    ("posture target inf array", lambda r, o: wbik.PostureTask(r).set_target(np.full(6, np.inf)),
     "nq = 6) must be finite numbers"),
    ("vector zero", lambda r, o: wbik.VectorTask(r, "tool0", [0, 0, 0]), "zero vector"),
    ("axis a string", lambda r, o: wbik.LookAtTask(r, "tool0", "x"), "axis must be numbers"),
    ("CoM axes a number", lambda r, o: wbik.ComTask(r, axes=5), "CoM axes must be letters"),
    ("CoM axes repeated", lambda r, o: wbik.ComTask(r, axes="xx"), "each once"),
    ("joint-limit margin NaN", lambda r, o: wbik.JointLimitTask(r, np.nan),
     "joint-limit margin must be finite"),
    ("joint-limit margin zero", lambda r, o: wbik.JointLimitTask(r, 0.0), "must be > 0"),
    ("joint-limit margin a string", lambda r, o: wbik.JointLimitTask(r, "0.1"),
     "joint-limit margin must be a number"),
    ("coupling empty", lambda r, o: wbik.JointCouplingTask(r, {}), "at least one"),
    ("coupling a list", lambda r, o: wbik.JointCouplingTask(r, ["elbow_joint"]), "at least one"),
    ("coupling NaN", lambda r, o: wbik.JointCouplingTask(r, {"elbow_joint": np.nan}),
     "coefficient of 'elbow_joint' must be finite"),
    ("coupling offset infinite", lambda r, o: wbik.JointCouplingTask(r, {"elbow_joint": 1},
                                                                     np.inf),
     "offset must be finite"),
    ("coupling unknown joint", lambda r, o: wbik.JointCouplingTask(r, {"elbw": 1}),
     "unknown joint 'elbw'"),
    ("damping joints a string", lambda r, o: wbik.DampingTask(r, joints="elbow_joint"),
     "joints must be a list"),
    ("damping unknown joint", lambda r, o: wbik.DampingTask(r, joints=["nope"]),
     "unknown joint 'nope'"),
    ("distance negative", lambda r, o: wbik.DistanceTask(r, "tool0", "base_link", distance=-1),
     "a distance (m) must be >= 0"),
    ("distance NaN", lambda r, o: wbik.DistanceTask(r, "tool0", "base_link", distance=np.nan),
     "a distance (m) must be finite"),
    # targets
    ("a 3x3 matrix as a pose", lambda r, o: _frame(r).set_target(np.eye(3)),
     "a pose is an SE3, a 4x4 homogeneous matrix or (position, quat_wxyz)"),
    ("a scaled 4x4 pose", lambda r, o: _frame(r).set_target(_scaled(2.0)),
     "a rotation matrix must be orthonormal with determinant +1"),
    ("a sheared 4x4 pose", lambda r, o: _frame(r).set_target(_sheared()), "orthonormal"),
    ("a mirrored 4x4 pose", lambda r, o: _frame(r).set_target(np.diag([1.0, 1, -1, 1])),
     "determinant +1"),
    ("a 4x4 pose with a bad last row", lambda r, o: _frame(r).set_target(_last_row()),
     "last row must be [0, 0, 0, 1]"),
    ("a NaN 4x4 pose", lambda r, o: _frame(r).set_target(np.full((4, 4), np.nan)),
     "must be finite numbers"),
    ("a mirrored SE3", lambda r, o: _frame(r).set_target(pin.SE3(np.diag([1.0, 1, -1]),
                                                                  np.zeros(3))),
     "determinant +1"),
    ("an SE3 at NaN", lambda r, o: _frame(r).set_target(pin.SE3(np.eye(3),
                                                                 np.array([np.nan, 0, 0]))),
     "a position (m) must be finite"),
    ("an SE3 far away", lambda r, o: _frame(r).set_target(pin.SE3(np.eye(3),
                                                                   np.array([1e300, 0, 0]))),
     "magnitude at most 1e+09"),
    ("a pose tuple with 2 numbers", lambda r, o: _frame(r).set_target(([1, 2], [1, 0, 0, 0])),
     "a position (m) must be 3 numbers, got 2"),
    ("a pose tuple with a zero quaternion", lambda r, o: _frame(r).set_target(
        ([0, 0, 0], [0, 0, 0, 0])), "not all zero"),
    ("a pose tuple with a NaN quaternion", lambda r, o: _frame(r).set_target(
        ([0, 0, 0], [np.nan, 0, 0, 1])), "a quaternion (w, x, y, z) must be finite"),
    ("a pose as a string", lambda r, o: _frame(r).set_target("home"), "a pose is an SE3"),
    ("a pose as None", lambda r, o: _frame(r).set_target(None), "a pose is an SE3"),
    ("a pose as a dict", lambda r, o: _frame(r).set_target({"position": [0, 0, 0]}),
     "a pose is an SE3"),
    ("a relative frame target 3x3", lambda r, o: wbik.RelativeFrameTask(
        r, "tool0", "base_link").set_target(np.eye(3)), "a pose is an SE3"),
    ("a position target of 2", lambda r, o: wbik.PositionTask(r, "tool0").set_target([1, 2]),
     "target position must be 3 finite numbers"),
    ("a position target NaN", lambda r, o: wbik.PositionTask(r, "tool0").set_target(
        [np.nan, 0, 0]), "target position must be finite"),
    ("a CoM target a string", lambda r, o: wbik.ComTask(r).set_target("up"),
     "CoM target must be numbers"),
    ("an orientation target 4x4", lambda r, o: wbik.OrientationTask(r, "tool0").set_target(
        np.eye(4)), "a quaternion needs 4 finite numbers"),
    ("an orientation target scaled", lambda r, o: wbik.OrientationTask(r, "tool0").set_target(
        2 * np.eye(3)), "orthonormal"),
    ("an orientation target a string", lambda r, o: wbik.OrientationTask(
        r, "tool0").set_target("up"), "target rotation"),
    ("a posture target too short", lambda r, o: wbik.PostureTask(r).set_target(np.zeros(3)),
     "posture target (robot 'ur5', nq = 6) must be 6 numbers, got 3"),
    ("a posture target NaN", lambda r, o: wbik.PostureTask(r).set_target(np.full(6, np.nan)),
     "must be finite numbers"),
    ("an alignment value of 2", lambda r, o: wbik.AlignmentTask(r, "tool0").set_target(2.0),
     "a cosine in [-1, 1], got 2.0"),
    ("an alignment value NaN", lambda r, o: wbik.AlignmentTask(r, "tool0").set_target(np.nan),
     "must be finite"),
    ("an alignment value a string", lambda r, o: wbik.AlignmentTask(r, "tool0").set_target("1"),
     "must be a number"),
    ("a direction zero", lambda r, o: wbik.VectorTask(r, "tool0").set_target([0, 0, 0]),
     "zero vector"),
    ("a look-at point infinite", lambda r, o: wbik.LookAtTask(r, "tool0").set_target(
        [np.inf, 0, 0]), "point to look at must be finite"),
    ("a coupling offset a string", lambda r, o: wbik.JointCouplingTask(
        r, {"elbow_joint": 1}).set_target("0"), "offset must be a number"),
    ("a target for a joint-limit task", lambda r, o: wbik.JointLimitTask(r).set_target(0),
     "a joint-limit task has no target"),
    ("a target for a damping task", lambda r, o: wbik.DampingTask(r).set_target(0),
     "a damping task has no target"),
    # another robot's configuration
    ("errors on another robot", lambda r, o: _frame(r).errors(wbik.Configuration(o["panda"])),
     "was built on robot 'ur5', the configuration is of robot 'panda'"),
    ("evaluate on another robot", lambda r, o: wbik.PostureTask(r).evaluate(
        wbik.Configuration(o["panda"])), "was built on robot 'ur5'"),
    ("hold on another robot", lambda r, o: wbik.ComTask(r).set_target_from_configuration(
        wbik.Configuration(o["planar3"])), "was built on robot 'ur5'"),
    ("evaluate on a q", lambda r, o: _frame(r).evaluate(r.q0), "needs a wbik.Configuration"),
    # solvers
    ("classical with infinite damping", lambda r, o: wbik.ClassicalSolver(
        wbik.Stack(r.nv, [_frame(r)]), np.inf), "the classical solver's damping must be finite"),
    ("classical with NaN damping", lambda r, o: wbik.ClassicalSolver(
        wbik.Stack(r.nv, [_frame(r)]), np.nan), "damping must be finite"),
    ("classical with negative damping", lambda r, o: wbik.ClassicalSolver(
        wbik.Stack(r.nv, [_frame(r)]), -1.0), "damping must be >= 0"),
    ("classical with a string damping", lambda r, o: wbik.ClassicalSolver(
        wbik.Stack(r.nv, [_frame(r)]), "1e-6"), "damping must be a number"),
    ("classical on a list", lambda r, o: wbik.ClassicalSolver([_frame(r)]),
     "a solver needs a wbik.Stack"),
    ("damped pinv infinite damping", lambda r, o: wbik.solvers.damped_pinv(np.eye(3), np.inf),
     "damping must be in [0, 1e+09]"),
    ("a backend by number", lambda r, o: wbik.WeightedSolver(_stack(r), 5),
     "a QP back end is named by a string"),
    ("an unknown backend", lambda r, o: wbik.WeightedSolver(_stack(r), "dapq"),
     "unknown QP solver 'dapq'"),
    ("a stack of another robot", lambda r, o: wbik.WeightedSolver(_stack(r)).solve(
        wbik.Configuration(o["panda"]), 0.01), "nv = 6"),
]


@pytest.mark.parametrize("case", API_CASES, ids=[c[0] for c in API_CASES])
def test_api_raises_a_short_wbik_error(ur5, others, case):
    _, call, expected = case
    with pytest.raises(WbikError) as info:
        call(ur5, others)
    message = str(info.value)
    assert expected in message, message
    assert len(message) < MAX_MESSAGE, len(message)


def test_integrate_refuses_and_leaves_q_unchanged(ur5):
    conf = wbik.Configuration(ur5)
    q = conf.q.copy()
    with pytest.raises(WbikError):
        conf.integrate(np.full(6, np.nan))
    assert np.array_equal(conf.q, q)


def test_quadprog_without_regularisation_is_a_reported_failure_not_a_traceback(ur5):
    """regularization: 0, which the docs allow, leaves quadprog a singular Hessian."""
    stack = wbik.Stack(ur5.nv, [wbik.PositionTask(ur5, "tool0")],
                       [wbik.ConfigurationLimit(ur5), wbik.VelocityLimit(ur5)], regularization=0)
    solver = wbik.WeightedSolver(stack, "quadprog")
    dq = solver.solve(wbik.Configuration(ur5), 0.01)
    assert np.array_equal(dq, np.zeros(ur5.nv)) and not solver.report.ok
    assert "quadprog" in solver.report.status and "positive definite" in solver.report.status
    assert solver.failures == 1


def test_quadprog_without_regularisation_in_a_run(tmp_path):
    summary = tmp_path / "s.json"
    _, res = check(tmp_path, "robot: ur5\nduration: 0.02\nsolver: {backend: quadprog, "
                             "regularization: 0}\ntasks: [{type: position, frame: tool0}]\n",
                   command="run", extra=("--summary", str(summary)))
    assert_exit(res, 0, [])
    assert json.loads(summary.read_text())["solver_failures"] > 0


def test_classical_solver_never_returns_nan(ur5):
    stack = wbik.Stack(ur5.nv, [_frame(ur5)])
    solver = wbik.ClassicalSolver(stack, 1e9)  # the largest damping: a tiny step, not NaN
    dq = solver.solve(wbik.Configuration(ur5), 0.01)
    assert np.all(np.isfinite(dq)) and solver.report.ok


# ---- JSON summaries -------------------------------------------------------------------------

def _strict(text: str):
    def refuse(name):
        raise AssertionError(f"{name} in a JSON summary")
    return json.loads(text, parse_constant=refuse)


def test_json_safe_writes_null_for_non_finite_numbers():
    value = {"a": float("inf"), "b": [float("nan"), 1.0, np.float64(-np.inf)], "c": np.array(
        [1.0, np.nan]), "d": (np.int64(3), np.bool_(True)), "e": "text"}
    out = json_safe(value)
    assert out == {"a": None, "b": [None, 1.0, None], "c": [1.0, None], "d": [3, True],
                   "e": "text"}
    _strict(json.dumps(out, allow_nan=False))


def test_a_run_summary_is_strict_json(tmp_path):
    summary = tmp_path / "s.json"
    _, res = check(tmp_path, "robot: planar3\nduration: 0.05\ntasks:\n  - {type: posture}\n"
                             "  - {type: joint_limits}\n", command="run",
                   extra=("--summary", str(summary)))
    assert_exit(res, 0, [])
    _strict(summary.read_text())


# ---- `wbik check` catches what `wbik run` would ---------------------------------------------

@pytest.mark.parametrize("case", VALUE_CASES[::7] + FILE_CASES[:6],
                         ids=[c[0] for c in VALUE_CASES[::7] + FILE_CASES[:6]])
def test_run_refuses_the_same_files_the_same_way(tmp_path, case):
    _, text, expected = case
    path, checked = check(tmp_path, text)
    _, ran = check(tmp_path, text, command="run")
    assert_exit(ran, 2, expected, path)
    assert ran.stderr == checked.stderr


# ---- determinism ----------------------------------------------------------------------------

@pytest.mark.parametrize("config, duration", [("panda_circle.yaml", 0.3),
                                              ("talos_priorities.yaml", 0.1),
                                              ("panda_obstacle.yaml", 0.2)])
def test_the_same_config_gives_bit_identical_trajectories(config, duration):
    from wbik.loop import run_setup

    runs = []
    for _ in range(2):
        setup = load_setup(data_dir("configs") / config, duration=duration)
        record = run_setup(setup)
        runs.append(np.array(record.q))
    assert runs[0].shape[0] == round(duration / setup.dt) + 1 or runs[0].shape[0] > 1
    assert np.array_equal(runs[0], runs[1])  # bit for bit, not approximately
    assert runs[0].tobytes() == runs[1].tobytes()


def test_bit_identical_across_processes_and_hash_seeds(tmp_path):
    """Two processes with different string-hash seeds (set and dict orders of names) write
    the same trajectory, bit for bit."""
    import os
    import subprocess
    import sys

    outs = []
    for seed in ("1", "2"):
        out = tmp_path / f"run{seed}.npz"
        env = {**os.environ, "PYTHONHASHSEED": seed}
        res = subprocess.run([sys.executable, "-m", "wbik", "run",
                              str(data_dir("configs") / "talos_self_collision.yaml"),
                              "--duration", "0.05", "--out", str(out), "--quiet"],
                             capture_output=True, text=True, env=env, timeout=300)
        assert res.returncode == 0, res.stderr
        outs.append(np.load(out))
    assert sorted(outs[0].files) == sorted(outs[1].files)
    for key in outs[0].files:
        a, b = outs[0][key], outs[1][key]
        assert a.tobytes() == b.tobytes(), key


# ---- the corpus is large and covers every kind ----------------------------------------------

def test_the_corpus_is_large_enough():
    cases = (len(VALUE_CASES) + len(FILE_CASES) + len(ROBOT_CASES) + len(SRDF_CASES)
             + len(OPTION_CASES) + len(RUN_OPTIONS) + len(API_CASES))
    assert cases >= 150, cases


def test_read_config_and_build_setup_in_process(tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text("robot: planar3\ndt: 1e-2\nduration: 0.1\n" + TASKS)
    cfg, src = read_config(path)
    assert cfg.dt == 0.01
    setup = build_setup(cfg, src)
    assert setup.dt == 0.01
    with pytest.raises(ConfigError):
        read_config(path, "robot: planar3\ndt: '1e-2'\n" + TASKS)
