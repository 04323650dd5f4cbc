"""The seeds' three-link planar arm: forward kinematics and Jacobian in closed form."""

from __future__ import annotations

import numpy as np

import wbik

L0 = 0.5  # base offset of planar3.urdf; unit links


def closed_form(q):
    q1, q12, q123 = q[0], q[0] + q[1], q[0] + q[1] + q[2]
    s, c = np.sin, np.cos
    r = np.array([L0 + c(q1) + c(q12) + c(q123), s(q1) + s(q12) + s(q123), 0.0])
    J = np.array([
        [-s(q1) - s(q12) - s(q123), -s(q12) - s(q123), -s(q123)],
        [c(q1) + c(q12) + c(q123), c(q12) + c(q123), c(q123)],
        [0.0, 0.0, 0.0],
    ])
    return r, J


def test_position_jacobian_equals_closed_form_at_seeds_example():
    robot = wbik.load_robot("planar3")
    q = np.array([np.pi / 6, np.pi / 3, np.pi / 3])
    assert np.allclose(robot.posture("seeds_example"), q)
    conf = wbik.Configuration(robot, q)
    task = wbik.PositionTask(robot, "end_effector")
    task.set_target([0.0, 0.0, 0.0])
    e, J = task.evaluate(conf)
    r, J_expected = closed_form(q)
    # The exact numbers: c1 = sqrt(3)/2, c12 = 0, c123 = -sqrt(3)/2; s1 = 1/2, s12 = 1,
    # s123 = 1/2.
    assert np.allclose(J_expected, [[-2, -1.5, -0.5], [0, -np.sqrt(3) / 2, -np.sqrt(3) / 2],
                                    [0, 0, 0]], atol=1e-15)
    assert np.allclose(e, r, atol=1e-12)
    assert np.allclose(J, J_expected, atol=1e-12)


def test_jacobian_closed_form_at_random_configurations():
    robot = wbik.load_robot("planar3")
    task = wbik.PositionTask(robot, "ee")
    for q in np.random.default_rng(0).uniform(-3, 3, (20, 3)):
        e, J = task.evaluate(wbik.Configuration(robot, q))
        r, J_expected = closed_form(q)
        assert np.allclose(e, r, atol=1e-12) and np.allclose(J, J_expected, atol=1e-12)
