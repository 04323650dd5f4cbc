"""Every task's Jacobian against central finite differences on the manifold (q (+) dq)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbik
from conftest import random_configuration


def finite_difference(task, robot, q, eps=1e-6):
    conf = wbik.Configuration(robot, q)
    J = np.zeros((task.dim, robot.nv))
    for i in range(robot.nv):
        dq = np.zeros(robot.nv)
        dq[i] = eps
        conf.update(pin.integrate(robot.model, q, dq))
        plus = task.evaluate(conf)[0]
        conf.update(pin.integrate(robot.model, q, -dq))
        minus = task.evaluate(conf)[0]
        J[:, i] = (plus - minus) / (2 * eps)
    return J


def make_tasks(robot, rng, frame):
    """One task of each type, with targets away from the current value."""
    far = wbik.Configuration(robot, random_configuration(robot, rng))
    frame_task = wbik.FrameTask(robot, frame, position_weight=[1, 2, 3])
    frame_task.set_target_from_configuration(far)
    position = wbik.PositionTask(robot, frame, offset=[0.05, -0.02, 0.1])
    position.set_target_from_configuration(far)
    orientation = wbik.OrientationTask(robot, frame)
    orientation.set_target_from_configuration(far)
    com = wbik.ComTask(robot)
    com.set_target_from_configuration(far)
    posture = wbik.PostureTask(robot)
    posture.set_target_from_configuration(far)
    return [frame_task, position, orientation, com, posture]


@pytest.mark.parametrize("name, frame", [("panda", "panda_hand"),
                                         ("talos", "gripper_left_base_link"),
                                         ("ur5", "tool0")])
def test_task_jacobians_match_finite_differences(robots, name, frame):
    robot = robots(name)
    rng = np.random.default_rng(7)
    for trial in range(3):
        q = random_configuration(robot, rng)
        for task in make_tasks(robot, rng, frame):
            _, J = task.evaluate(wbik.Configuration(robot, q))
            J_fd = finite_difference(task, robot, q)
            err = np.max(np.abs(J - J_fd))
            assert err < 1e-6 * max(1.0, np.max(np.abs(J))), (name, trial, task, err)


def test_residuals_vanish_at_target(robots):
    robot = robots("talos")
    conf = wbik.Configuration(robot, random_configuration(robot, np.random.default_rng(3)))
    for task in make_tasks(robot, np.random.default_rng(4), "left_sole_link")[:5]:
        task.set_target_from_configuration(conf)
        assert np.max(np.abs(task.evaluate(conf)[0])) < 1e-12, task


def test_damping_adds_its_weight_to_the_hessian(robots):
    """DampingTask has no residual in q (its J is the identity on dq): it adds w I to H."""
    robot = robots("panda")
    conf = wbik.Configuration(robot)
    posture = wbik.PostureTask(robot, weight=0.3)
    bare = wbik.Stack(robot.nv, [posture], regularization=0.0).build(conf, 0.01)
    H0 = bare.H.copy()
    damped = wbik.Stack(robot.nv, [posture, wbik.DampingTask(robot, weight=0.02)],
                        regularization=0.0).build(conf, 0.01)
    assert np.allclose(damped.H - H0, 0.02 * np.eye(robot.nv), atol=1e-15)
