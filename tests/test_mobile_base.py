"""Mobile bases: a planar root joint (x, y, yaw) under a fixed-base robot. Reaches, speeds and
distances are recomputed from the written trajectory with plain Pinocchio (the hand from the
unmodified example-robot-data TIAGo placed at the base's pose), and every run has a twin
(the base locked, the base weighted more) that the checks tell apart."""

from __future__ import annotations

import csv
import json

import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner

import wbik
from wbik.cli import main
from wbik.collision import collision_geometry, select_pairs
from wbik.config.build import build_setup, load_setup
from wbik.config.load import read_config
from wbik.loop import run_setup
from wbik.output import coordinate_names
from wbik.resources import data_dir

CONFIG = data_dir("configs") / "tiago_base_reach.yaml"
TARGET = np.array([1.4, -0.2, 0.9])  # the config's last waypoint (m, world)
BASE_LIMIT = np.array([0.5, 0.5, 1.0])  # the config's max_velocity: vx, vy (m/s), wz (rad/s)
TIAGO_ARM = ["torso_lift_joint", *(f"arm_{i}_joint" for i in range(1, 8))]
PLANAR3 = data_dir("robots") / "planar3.urdf"  # no meshes: loads in milliseconds


@pytest.fixture(scope="module")
def tiago():
    return wbik.load_robot("tiago", mobile_base=True)


@pytest.fixture(scope="module")
def plain_tiago():
    """example-robot-data's TIAGo as it ships (hand and wheel joints too), no wbik involved."""
    import example_robot_data

    robot = example_robot_data.load("tiago")
    return robot.model, robot.q0


def hand_position(plain_tiago, columns: dict[str, float]) -> np.ndarray:
    """The palm's world position: the plain model's forward kinematics at the arm's joint
    values, placed at the base's pose (x, y, yaw; at the origin without a base)."""
    model, q0 = plain_tiago
    q = q0.copy()
    for joint in TIAGO_ARM:
        q[model.idx_qs[model.getJointId(joint)]] = columns[f"q.{joint}"]
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    hand = data.oMf[model.getFrameId("hand_palm_link")].translation
    x, y = columns.get("q.mobile_base.x", 0.0), columns.get("q.mobile_base.y", 0.0)
    yaw = np.arctan2(columns.get("q.mobile_base.sin", 0.0), columns.get("q.mobile_base.cos", 1.0))
    return pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, yaw), np.array([x, y, 0.0])).act(hand)


def read_csv(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return [{k: float(v) for k, v in r.items()} for r in rows]


def run_in_process(edit=None):
    """The config run in process (``edit`` changes the validated config first): the robot and
    one {column: value} row per tick, as the CSV would have them."""
    cfg, src = read_config(CONFIG)
    if edit is not None:
        edit(cfg)
    setup = build_setup(cfg, src)
    record = run_setup(setup)
    names = coordinate_names(setup.robot)
    rows = [dict(zip((f"q.{n}" for n in names), q)) for q in record.q]
    return setup, rows


@pytest.fixture(scope="module")
def base_run():
    """The config as it is (base weight 0.1), in process."""
    return run_in_process()


def base_travel(rows) -> float:
    """m the base centre travelled (0 without a base)."""
    xy = np.array([[r.get("q.mobile_base.x", 0.0), r.get("q.mobile_base.y", 0.0)] for r in rows])
    return float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))


# ---- the model ------------------------------------------------------------------------------
def test_the_base_is_a_planar_root_joint_under_the_whole_robot(robots, tiago, plain_tiago):
    arm = robots("tiago")
    assert (tiago.nq, tiago.nv) == (arm.nq + 4, arm.nv + 3)
    assert tiago.model.names[1] == "mobile_base"
    assert tiago.model.joints[1].shortname() == "JointModelPlanar"
    assert tiago.mobile_base and not arm.mobile_base and not tiago.floating_base
    assert tiago.base_v == slice(0, 3) and arm.base_v == slice(0, 0)
    # the registry's locked joints stay locked; every posture gets the base at (0, 0, yaw 0)
    assert tiago.joint_names == ["mobile_base", *arm.joint_names]
    assert set(tiago.postures) == set(arm.postures)
    for name, q in tiago.postures.items():
        assert np.array_equal(q, np.concatenate([[0.0, 0.0, 1.0, 0.0], arm.postures[name]]))
    # the base bounds the step like any joint: its limits, then the arm's URDF limits
    assert np.array_equal(tiago.velocity_limit, np.concatenate([BASE_LIMIT, arm.velocity_limit]))
    assert np.array_equal(wbik.VelocityLimit(tiago).limit[:3], BASE_LIMIT)
    assert not set(tiago.limited_v) & {0, 1, 2}  # no position limits on the base
    # the base's velocities are in its own axes: turned 90 degrees, vx drives along world y
    q = tiago.q0
    q[2:4] = [0.0, 1.0]
    ahead = pin.integrate(tiago.model, q, np.eye(tiago.nv)[0])
    assert np.allclose(ahead[:4], [0.0, 1.0, 0.0, 1.0], atol=1e-12)
    # geometry moves with the base: both models re-rooted, every geometry kept
    assert tiago.collision_model.ngeoms == arm.collision_model.ngeoms
    assert tiago.visual_model.ngeoms == arm.visual_model.ngeoms
    # forward kinematics at a moved base = the base pose times the plain model's
    q = tiago.q0
    q[:4] = [0.3, -0.2, np.cos(0.7), np.sin(0.7)]
    columns = dict(zip((f"q.{n}" for n in coordinate_names(tiago)), q))
    conf = wbik.Configuration(tiago, q)
    assert np.allclose(conf.frame_pose(tiago.frame_id("hand_palm_link")).translation,
                       hand_position(plain_tiago, columns), atol=1e-12)


def test_collision_pairs_and_the_srdf_survive(robots):
    """panda ships an SRDF: the same pairs before and after the base, by name."""
    arm, mobile = robots("panda"), wbik.load_robot("panda", mobile_base=True)

    def named(g):
        return sorted((g.geometryObjects[p.first].name, g.geometryObjects[p.second].name)
                      for p in g.collisionPairs)

    assert len(arm.collision_model.collisionPairs) > 0
    assert named(mobile.collision_model) == named(arm.collision_model)
    a = select_pairs(arm, collision_geometry(arm))
    b = select_pairs(mobile, collision_geometry(mobile))
    assert [a.pair_name(*p) for p in a.enabled] == [b.pair_name(*p) for p in b.enabled]
    assert a.counts() == b.counts() and a.counts()["srdf"] > 0


def test_posture_damping_and_sampling_leave_the_base_alone(tiago):
    posture = wbik.PostureTask(tiago)
    assert posture.dim == tiago.nv - 3 and posture.selection[0] == 3
    base = wbik.DampingTask(tiago, [1.0, 2.0, 3.0], joints=["mobile_base"], name="base_motion")
    assert base.dim == 3 and np.array_equal(base.selection, [0, 1, 2])
    _, J = base.evaluate(wbik.Configuration(tiago))
    assert np.array_equal(J, np.eye(tiago.nv)[:3])
    arm = wbik.DampingTask(tiago, joints=["arm_*"])
    assert np.array_equal(arm.selection, np.arange(4, 11))
    assert wbik.DampingTask(tiago).dim == tiago.nv  # default: every joint
    # the stack weighs exactly those coordinates
    stack = wbik.Stack(tiago.nv, [base])
    assert np.array_equal(np.diag(stack.build(wbik.Configuration(tiago), 0.01).H)[:4] > 1e-3,
                          [True, True, True, False])
    # random configurations (IK restarts, SRDF sampling) keep the base where it is
    start = tiago.q0
    start[:4] = [1.0, 2.0, 0.0, 1.0]
    q = tiago.random_configuration(np.random.default_rng(0), base=start)
    assert np.array_equal(q[:4], start[:4]) and not np.array_equal(q[4:], start[4:])
    with pytest.raises(wbik.WbikError, match="3 numbers"):
        wbik.DampingTask(tiago, [1.0, 2.0], joints=["mobile_base"])
    with pytest.raises(wbik.UnknownNameError, match="mobile_base"):
        wbik.DampingTask(tiago, joints=["mobile_bas"])


def test_converged_ik_moves_the_base_too(tiago, plain_tiago):
    goal = np.array([2.0, 1.0, 0.9])  # 2.2 m away: out of the arm's reach
    result = wbik.solve_ik(tiago, {"hand_palm_link": goal}, time_budget=0.5)
    assert result.converged and np.linalg.norm(result.q[:2]) > 1.0
    columns = dict(zip((f"q.{n}" for n in coordinate_names(tiago)), result.q))
    assert np.linalg.norm(hand_position(plain_tiago, columns) - goal) < 1e-5


def test_locking_the_base_gives_the_fixed_robot_back(robots):
    locked = wbik.load_robot("tiago", mobile_base=True,
                             locked_joints=["hand_*", "wheel_*", "mobile_base"])
    arm = robots("tiago")
    assert not locked.mobile_base and locked.joint_names == arm.joint_names
    assert np.array_equal(locked.q0, arm.q0)


# ---- runs -----------------------------------------------------------------------------------
def test_the_base_reaches_across_the_table_within_its_limits(tmp_path, tiago, plain_tiago):
    out, summary = tmp_path / "run.csv", tmp_path / "s.json"
    res = CliRunner().invoke(main, ["run", str(CONFIG), "--out", str(out), "--summary",
                                    str(summary), "--quiet"])
    assert res.exit_code == 0, res.output
    rows = read_csv(out)
    names = [f"q.{n}" for n in coordinate_names(tiago)]
    assert names[:4] == ["q.mobile_base.x", "q.mobile_base.y", "q.mobile_base.cos",
                         "q.mobile_base.sin"]
    t = np.array([r["time"] for r in rows])
    qs = np.array([[r[n] for n in names] for r in rows])
    # speeds from consecutive q (plain Pinocchio), against the base's and the URDF's limits
    import example_robot_data

    urdf = example_robot_data.load("tiago").model
    limits = np.concatenate([BASE_LIMIT, [urdf.velocityLimit[urdf.idx_vs[urdf.getJointId(j)]]
                                          for j in tiago.joint_names[1:]]])
    step = np.abs([pin.difference(tiago.model, a, b) for a, b in zip(qs[:-1], qs[1:])])
    dt = np.diff(t)[:, None]
    excess = step - limits * dt  # the CSV's 9 digits: q within 5e-9, a step within 3e-8
    assert excess.max() <= 3e-8, excess.max(axis=0)
    assert (step / dt / limits)[:, :2].max() > 0.99  # the base drove at its limit
    # every one-dof joint inside the URDF's position limits, by name
    for j in tiago.joint_names[1:]:
        k = tiago.model.idx_qs[tiago.model.getJointId(j)]
        i = urdf.idx_qs[urdf.getJointId(j)]
        if tiago.model.nqs[tiago.model.getJointId(j)] == 1:
            assert urdf.lowerPositionLimit[i] - 1e-9 <= qs[:, k].min(), j
            assert qs[:, k].max() <= urdf.upperPositionLimit[i] + 1e-9, j
    # the hand, recomputed from the final q, is on target; the base did the travelling
    assert np.linalg.norm(hand_position(plain_tiago, rows[-1]) - TARGET) < 1e-3
    assert 0.4 < rows[-1]["q.mobile_base.x"] < 0.8 - 0.25  # table edge less the base's half
    s = json.loads(summary.read_text())
    assert s["nv"] == tiago.nv and s["limits"]["max_violation"] == 0.0
    assert s["collision"]["min_distance"] >= s["collision"]["safety_distance"] - 1e-3
    assert "base_motion" in s["tasks"]


def test_the_base_goes_further_than_the_arm_alone(plain_tiago, base_run):
    """The same targets with the base's joint locked: the arm alone ends far short."""
    def lock(cfg):
        cfg.robot.locked_joints = ["hand_*", "wheel_*", "mobile_base"]

    locked_setup, locked = run_in_process(lock)
    assert base_run[0].robot.mobile_base and not locked_setup.robot.mobile_base
    with_base = np.linalg.norm(hand_position(plain_tiago, base_run[1][-1]) - TARGET)
    arm_alone = np.linalg.norm(hand_position(plain_tiago, locked[-1]) - TARGET)
    assert with_base < 1e-3 and arm_alone > 0.3, (with_base, arm_alone)


def test_a_larger_base_weight_moves_the_base_less(base_run):
    def heavy(cfg):
        cfg.robot.mobile_base.weight = [10.0] * 3

    light_setup, light = base_run
    heavy_setup, heavy_rows = run_in_process(heavy)
    weights = {t.name: t.weight for t in heavy_setup.tasks}
    assert np.array_equal(weights["base_motion"], [10.0] * 3)
    assert np.array_equal({t.name: t.weight for t in light_setup.tasks}["base_motion"],
                          [0.1] * 3)
    assert base_travel(heavy_rows) < 0.8 * base_travel(light), (base_travel(heavy_rows),
                                                                base_travel(light))


def test_no_weight_no_base_motion_task_and_the_lowest_priority(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(f"robot: {{urdf: {PLANAR3}, mobile_base: true}}\n"
                    "tasks: [{type: posture, priority: 2}, {type: damping, joints: ['joint?']}]\n")
    setup = load_setup(path)
    assert [t.name for t in setup.tasks] == ["posture", "damping"]
    assert np.array_equal(setup.tasks[1].selection, [3, 4, 5])
    path.write_text(f"robot: {{urdf: {PLANAR3}, mobile_base: {{weight: [1, 2, 3]}}}}\n"
                    "tasks: [{type: posture, priority: 2}]\n")
    base = load_setup(path).tasks[-1]
    assert base.name == "base_motion" and base.priority == 2
    assert np.array_equal(base.weight, [1, 2, 3]) and np.array_equal(base.selection, [0, 1, 2])


def test_frames_lists_the_base_joint():
    res = CliRunner().invoke(main, ["frames", str(PLANAR3), "--mobile-base"])
    assert res.exit_code == 0, res.output
    assert "mobile base: True" in res.output
    line = next(x for x in res.output.splitlines() if x.strip().startswith("mobile_base"))
    assert line.split()[1:] == ["JointModelPlanar", "unlimited", "0.5", "0.5", "1"]


# ---- bad input ------------------------------------------------------------------------------
def test_a_floating_base_robot_is_refused(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("robot: {name: solo12, mobile_base: true}\ntasks: [{type: posture}]\n")
    res = CliRunner().invoke(main, ["check", str(path)])
    assert res.exit_code == 2, res.output
    assert f"{path}:1: robot: robot 'solo12' has a floating base" in res.output, res.output
    with pytest.raises(wbik.WbikError, match="exclude each other"):
        wbik.load_robot({"urdf": str(PLANAR3), "floating_base": True, "mobile_base": True})


@pytest.mark.parametrize("value, message", [
    ({"max_velocity": -1.0}, "finite and > 0"),
    ({"max_velocity": [0.5, float("nan"), 1.0]}, "finite and > 0"),
    ({"max_velocity": [0.5, 0.5]}, "one number or three"),
    ({"max_speed": 1.0}, "mapping with the key max_velocity"),
    ("fast", "true, false or a mapping"),
])
def test_bad_mobile_base_values_are_clear_errors(value, message):
    with pytest.raises(wbik.WbikError, match=message):
        wbik.load_robot(str(PLANAR3), mobile_base=value)


@pytest.mark.parametrize("block, where, message", [
    ("mobile_base: {max_velocity: -1}", ":3: robot.mobile_base.max_velocity", "> 0"),
    ("mobile_base: {max_velocity: [0.5, .nan, 1]}", "robot.mobile_base.max_velocity[1]",
     "finite"),
    ("mobile_base: {max_velocity: [0.5, 1]}", "robot.mobile_base.max_velocity",
     "expected 3 numbers, got 2"),
    ("mobile_base: {weight: -0.1}", "robot.mobile_base.weight", ">= 0"),
    ("mobile_base: {max_vel: 1}", "robot.mobile_base.max_vel", "unknown key"),
    ("mobile_base: 2", "robot.mobile_base", "valid dictionary"),
    ("mobile_base: true\n  floating_base: true", ":2: robot", "exclude each other"),
])
def test_bad_mobile_base_yaml_is_a_located_config_error(tmp_path, block, where, message):
    path = tmp_path / "s.yaml"
    path.write_text(f"robot:\n  urdf: {PLANAR3}\n  {block}\n"
                    "tasks: [{type: posture}]\n")
    with pytest.raises(wbik.ConfigError) as info:
        load_setup(path)
    assert str(path) in str(info.value) and where in str(info.value), info.value
    assert message in str(info.value), info.value


def test_bad_damping_joints_are_located(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(f"robot: {{urdf: {PLANAR3}, mobile_base: true}}\n"
                    "tasks:\n  - {type: damping, joints: [mobile_bse]}\n")
    with pytest.raises(wbik.ConfigError, match=r":3: tasks\[0\]: .*mobile_base"):
        load_setup(path)
    path.write_text(f"robot: {{urdf: {PLANAR3}, mobile_base: true}}\n"
                    "tasks:\n  - {type: damping, joints: []}\n")
    with pytest.raises(wbik.ConfigError, match=r"tasks\[0\]\.joints"):
        load_setup(path)
