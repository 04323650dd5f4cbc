"""The seeds' task catalogue and the extras: Jacobians against finite differences on a fixed
and a floating-base robot, and each task's meaning checked end to end."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbik
from conftest import random_configuration
from test_jacobians import finite_difference
from wbik.loop import run

FRAMES = {"panda": ("panda_hand", "panda_link3", ["panda_joint1", "panda_joint3"]),
          "talos": ("gripper_left_base_link", "gripper_right_base_link",
                    ["arm_left_4_joint", "arm_right_4_joint"])}


def catalogue(robot, a, b, joints):
    return [
        wbik.VectorTask(robot, a, vector=[0.3, 0.2, 1.0]),
        wbik.RelativePositionTask(robot, a, b, offset=[0.1, 0, 0.05],
                                  reference_offset=[0, 0.1, 0]),
        wbik.RelativeVectorTask(robot, a, b, vector=[1, 0, 0]),
        wbik.RelativeFrameTask(robot, a, b),
        wbik.AlignmentTask(robot, a, vector=[0, 1, 0], reference=[1, 1, 0]),
        wbik.RelativeAlignmentTask(robot, a, b, vector=[0, 0, 1], other_vector=[1, 0, 0]),
        wbik.JointLimitTask(robot, margin=0.6),
        wbik.JointCouplingTask(robot, {joints[0]: 1.0, joints[1]: -0.5}, offset=0.2),
        wbik.DistanceTask(robot, a, b, offset=[0, 0, 0.1], distance=0.3),
        wbik.LookAtTask(robot, b, axis=[0, 0, 1], offset=[0.05, 0, 0]),
        wbik.ComTask(robot, axes="xy"),
    ]


@pytest.mark.parametrize("name", sorted(FRAMES))
def test_catalogue_jacobians_match_finite_differences(robots, name):
    robot = robots(name)
    rng = np.random.default_rng(11)
    for trial in range(3):
        q = random_configuration(robot, rng)
        far = wbik.Configuration(robot, random_configuration(robot, rng))
        for task in catalogue(robot, *FRAMES[name]):
            if not isinstance(task, (wbik.JointLimitTask, wbik.JointCouplingTask)):
                task.set_target_from_configuration(far)
            if isinstance(task, wbik.LookAtTask):
                task.set_target([0.7, -0.4, 1.5])
            _, J = task.evaluate(wbik.Configuration(robot, q))
            err = np.max(np.abs(J - finite_difference(task, robot, q)))
            assert err < 1e-6 * max(1.0, np.max(np.abs(J))), (name, trial, task, err)


def solve(robot, tasks, seconds=2.0, conf=None, extra=(), posture_weight=1e-6):
    conf = conf or wbik.Configuration(robot)
    posture = wbik.PostureTask(robot, weight=posture_weight)
    posture.set_target_from_configuration(conf)
    stack = wbik.Stack(robot.nv, [*tasks, posture, *extra],
                       [wbik.ConfigurationLimit(robot), wbik.VelocityLimit(robot)])
    record = run(wbik.WeightedSolver(stack), conf, 0.005, seconds)
    assert max(record.violations) == 0.0
    return conf


def test_alignment_drives_the_tool_axis_to_a_world_direction(robots):
    robot = robots("panda")
    down = np.array([0.3, 0.0, -1.0]) / np.linalg.norm([0.3, 0.0, -1.0])
    align = wbik.AlignmentTask(robot, "panda_hand", vector=[0, 0, 1], reference=down, gain=0.3)
    assert align.value(wbik.Configuration(robot)) < 0.99
    # 1 - cos is quadratic in the angle, its cost quartic: no posture pull to compete with
    conf = solve(robot, [align], posture_weight=0.0)
    assert abs(align.value(conf) - 1.0) < 1e-4


def test_vector_and_look_at(robots):
    robot = robots("ur5")
    look = wbik.LookAtTask(robot, "tool0", axis=[0, 0, 1], gain=0.3)
    look.set_target([0.6, 0.4, 0.2])
    conf = solve(robot, [look])
    assert look.errors(conf)["angle_error"] < 1e-4
    vec = wbik.VectorTask(robot, "tool0", vector=[0, 0, 1], gain=0.3)
    vec.set_target([0, 0, -1])
    conf = solve(robot, [vec])
    assert np.allclose(vec.value(conf), [0, 0, -1], atol=1e-4)


def test_relative_frame_dual_arm_hand_to_hand(robots):
    """TALOS brings its hands 30 cm apart, facing each other, feet and CoM held."""
    robot = robots("talos")
    conf = wbik.Configuration(robot)
    rel = wbik.RelativeFrameTask(robot, "left_hand", "right_hand", orientation_weight=0.1,
                                 gain=0.05)
    goal = pin.SE3(pin.exp3(np.array([np.pi, 0, 0])), np.array([0.0, 0.3, 0.0]))
    rel.set_target(goal)
    feet = [wbik.FrameTask(robot, f, 1e4, 1e4) for f in ("left_foot", "right_foot")]
    com = wbik.ComTask(robot, weight=10, axes="xy")
    for t in (*feet, com):
        t.set_target_from_configuration(conf)
    solve(robot, [rel, *feet, com], seconds=3.0, conf=conf)
    e = rel.errors(conf)
    assert e["position_error"] < 1e-3 and e["orientation_error"] < 1e-2, e
    assert feet[0].errors(conf)["position_error"] < 1e-4


def test_relative_position_and_vector(robots):
    robot = robots("panda")
    conf = wbik.Configuration(robot)
    rp = wbik.RelativePositionTask(robot, "panda_hand", "panda_link0", gain=0.3)
    rp.set_target(rp.value(conf) + [0.05, -0.05, 0.05])
    rv = wbik.RelativeVectorTask(robot, "panda_hand", "panda_link0", vector=[1, 0, 0],
                                 gain=0.3, weight=0.1)
    rv.set_target_from_configuration(conf)
    conf = solve(robot, [rp, rv], conf=conf)
    assert np.linalg.norm(rp.evaluate(conf)[0]) < 1e-4
    assert np.linalg.norm(rv.evaluate(conf)[0]) < 1e-3


def test_distance_and_coupling_and_com_xy(robots):
    robot = robots("panda")
    dist = wbik.DistanceTask(robot, "panda_hand", "panda_link0", distance=0.5, gain=0.3)
    couple = wbik.JointCouplingTask(robot, {"panda_joint1": 1.0, "panda_joint7": 1.0},
                                    offset=0.3, gain=0.3)
    conf = solve(robot, [dist, couple])
    assert abs(dist.value(conf) - 0.5) < 1e-5
    assert abs(conf.q[0] + conf.q[6] - 0.3) < 1e-5
    talos = robots("talos")
    conf = wbik.Configuration(talos)
    com = wbik.ComTask(talos, axes="xy", gain=0.2)
    com.set_target(conf.com() + [0.02, 0.01, 5.0])  # z is ignored
    feet = [wbik.FrameTask(talos, f, 1e4, 1e4) for f in ("left_foot", "right_foot")]
    for f in feet:
        f.set_target_from_configuration(conf)
    solve(talos, [com, *feet], conf=conf)
    assert np.linalg.norm(com.evaluate(conf)[0]) < 1e-4 and com.dim == 2


def test_joint_limit_task_pushes_joints_out_of_the_margin(robots):
    robot = robots("panda")
    q = robot.q0
    j4 = robot.model.idx_qs[robot.joint_id("panda_joint4")]
    q[j4] = robot.model.upperPositionLimit[j4] - 0.02  # 2 cm-rad from the limit
    conf = wbik.Configuration(robot, q)
    soft = wbik.JointLimitTask(robot, margin=0.2, gain=0.3)
    before = soft.evaluate(conf)[0][0]
    assert before > 0.5
    conf = solve(robot, [soft], conf=conf)
    assert soft.evaluate(conf)[0][0] < 1e-6


@pytest.mark.parametrize("make, message", [
    (lambda r: wbik.VectorTask(r, "tool0", vector=[0, 0, 0]), "zero vector"),
    (lambda r: wbik.AlignmentTask(r, "tool0").set_target(1.5), r"\[-1, 1\]"),
    (lambda r: wbik.ComTask(r, axes="xw"), "xyz"),
    (lambda r: wbik.JointCouplingTask(r, {}), "at least one"),
    (lambda r: wbik.DistanceTask(r, "tool0", "base_link", distance=-1), ">= 0"),
    (lambda r: wbik.RelativeFrameTask(r, "tool0", "basee_link"), "base_link"),
    (lambda r: wbik.JointLimitTask(r, margin=0), "> 0"),
])
def test_bad_task_parameters_are_clear_errors(robots, make, message):
    with pytest.raises(wbik.WbikError, match=message):
        make(robots("ur5"))


def test_a_frame_tasks_target_position_moves_its_origin_only(robots):
    """set_target_position: the target's origin moved, its orientation kept; the pose and the
    array given are neither kept nor changed; bad positions are clear errors and change
    nothing. PositionTask.set_target takes the same fast path (a copy)."""
    robot = robots("ur5")
    task = wbik.FrameTask(robot, "tool0")
    before = pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.2, 1.0), np.array([0.4, 0.1, 0.5]))
    task.set_target(before)
    kept = task.target
    p = np.array([0.2, -0.3, 0.6])
    task.set_target_position(p)
    p[0] = 9.0
    assert np.array_equal(task.target.translation, [0.2, -0.3, 0.6])
    assert np.array_equal(task.target.rotation, before.rotation)
    assert np.array_equal(kept.translation, [0.4, 0.1, 0.5])  # the old target untouched
    for given in (np.arange(6.0)[::2], np.array([[0.0, 2.0, 4.0]]), np.array([0, 2, 4])):
        task.set_target_position(given)  # (strided, 2-D, integers: as numpy holds them)
        assert np.array_equal(task.target.translation, [0.0, 2.0, 4.0])
        assert np.array_equal(task.target.rotation, before.rotation)
    task.set_target_position([1, 2, 3])  # any 3 numbers
    assert np.array_equal(task.target.translation, [1.0, 2.0, 3.0])
    for bad, message in (([1.0, np.nan, 0.0], "finite"), (np.array([np.inf, 0.0, 0.0]), "finite"),
                         (np.array([2e9, 0.0, 0.0]), "magnitude"), (np.zeros(4), "3 finite"),
                         ("abc", "numbers")):
        with pytest.raises(wbik.WbikError, match=message):
            task.set_target_position(bad)
        assert np.array_equal(task.target.translation, [1.0, 2.0, 3.0])
    position = wbik.PositionTask(robot, "tool0")
    position.set_target(p)
    p[1] = 7.0
    assert np.array_equal(position.target, [9.0, -0.3, 0.6])
