"""End to end: the robot gets there, inside its limits, on real robots."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import wbik
from wbik.loop import run


def reach_stack(robot, frame, target_q, constraints=True, gain=0.2, posture_weight=1e-6):
    conf = wbik.Configuration(robot)
    goal = wbik.Configuration(robot, target_q)
    hand = wbik.FrameTask(robot, frame, gain=gain)
    hand.set_target_from_configuration(goal)
    posture = wbik.PostureTask(robot, weight=posture_weight)
    posture.set_target_from_configuration(conf)
    limits = [wbik.ConfigurationLimit(robot), wbik.VelocityLimit(robot)] if constraints else []
    return conf, hand, wbik.WeightedSolver(wbik.Stack(robot.nv, [hand, posture], limits))


def assert_inside_limits(robot, record, dt):
    qs = np.array(record.q)
    assert np.all(qs[:, robot.limited_q] >= robot.lower)
    assert np.all(qs[:, robot.limited_q] <= robot.upper)
    steps = np.array([pin.difference(robot.model, a, b) for a, b in zip(qs[:-1], qs[1:])])
    assert np.all(np.abs(steps) <= robot.velocity_limit * dt + 1e-12)
    assert max(record.violations) == 0.0


def test_panda_reaches_a_reachable_pose(robots):
    robot = robots("panda")
    target_q = robot.q0 + np.array([0.4, 0.3, -0.3, 0.5, 0.2, -0.3, 0.4])
    assert robot.limit_violation(target_q) == 0
    conf, hand, solver = reach_stack(robot, "panda_hand", target_q)
    dt = 0.005
    record = run(solver, conf, dt, 3.0)
    final = hand.errors(conf)
    assert final["position_error"] < 1e-4 and final["orientation_error"] < 1e-3, final
    assert_inside_limits(robot, record, dt)
    assert record.failures == 0


def test_unreachable_target_stays_inside_limits_and_reports_residual(robots):
    """A target 2 m away: the arm stretches toward it, never past a limit, never NaN."""
    robot = robots("panda")
    conf, hand, solver = reach_stack(robot, "panda_hand", robot.q0, gain=1.0)
    hand.target.translation = hand.target.translation + np.array([2.0, 0.0, 0.0])
    record = run(solver, conf, 0.005, 2.0)
    assert_inside_limits(robot, record, 0.005)
    assert np.all(np.isfinite(np.array(record.q)))
    assert 1.0 < hand.errors(conf)["position_error"] < 2.0  # reported residual, got closer


def test_talos_keeps_its_feet_while_the_hand_reaches(robots):
    robot = robots("talos")
    conf = wbik.Configuration(robot)
    feet = [wbik.FrameTask(robot, f, 1e4, 1e4) for f in ("left_sole_link", "right_sole_link")]
    com = wbik.ComTask(robot, weight=[1, 1, 0.01])
    hand = wbik.FrameTask(robot, "gripper_left_base_link", orientation_weight=0.1, gain=0.05)
    posture = wbik.PostureTask(robot, weight=1e-4)
    for t in (*feet, com, hand, posture):
        t.set_target_from_configuration(conf)
    start = hand.target.translation.copy()
    hand.target.translation = start + np.array([0.15, 0.0, 0.10])
    solver = wbik.WeightedSolver(wbik.Stack(robot.nv, [*feet, com, hand, posture],
                                            [wbik.ConfigurationLimit(robot),
                                             wbik.VelocityLimit(robot)]))
    record = run(solver, conf, 0.005, 2.0)
    for foot in feet:
        assert max(record.errors[foot.name]["position_error"]) < 1e-4
        assert max(record.errors[foot.name]["orientation_error"]) < 1e-4
    assert hand.errors(conf)["position_error"] < 0.1 * np.linalg.norm([0.15, 0, 0.1])
    assert_inside_limits(robot, record, 0.005)
    assert abs(np.linalg.norm(conf.q[3:7]) - 1.0) < 1e-12  # quaternion stays unit
