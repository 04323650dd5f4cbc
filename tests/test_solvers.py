"""QP back ends agree; the QP object is inspectable."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

import wbik


def panda_qp_solver(backend, robots):
    robot = robots("panda")
    conf = wbik.Configuration(robot)
    hand = wbik.FrameTask(robot, "panda_hand")
    hand.set_target_from_configuration(conf)
    hand.target.translation = hand.target.translation + np.array([0.3, -0.2, 0.1])
    stack = wbik.Stack(robot.nv, [hand, wbik.PostureTask(robot, weight=1e-3)],
                       [wbik.ConfigurationLimit(robot), wbik.VelocityLimit(robot)])
    return conf, wbik.WeightedSolver(stack, backend)


@pytest.mark.parametrize("backend", ["proxsuite", "quadprog", "clarabel"])
def test_back_ends_agree_with_daqp(robots, backend):
    if backend not in ("proxsuite", *qpsolvers.available_solvers):
        pytest.skip(f"{backend} not installed")
    conf, ref = panda_qp_solver("daqp", robots)
    _, other = panda_qp_solver(backend, robots)
    for _ in range(5):  # several ticks: proxsuite's warm start is exercised
        dq_ref = ref.solve(conf, 0.01)
        dq = other.solve(conf, 0.01)
        qp = ref.stack.qp
        assert np.any(np.isclose(dq_ref, qp.ub) | np.isclose(dq_ref, qp.lb))  # bounds active
        assert np.allclose(dq, dq_ref, atol=1e-6), (backend, dq - dq_ref)
        conf.integrate(dq_ref)


def test_unconstrained_step_is_the_regularised_least_squares_solution(robots):
    """With no active bound, dq = -(J^T W J + lambda I)^-1 J^T W gain e (the seeds' J#)."""
    robot = robots("ur5")
    conf = wbik.Configuration(robot)
    tool = wbik.FrameTask(robot, "tool0", position_weight=2.0, orientation_weight=0.5, gain=0.3)
    tool.set_target_from_configuration(conf)
    tool.target.translation = tool.target.translation + np.array([0.01, 0.0, -0.01])
    stack = wbik.Stack(robot.nv, [tool], regularization=1e-3)
    dq = wbik.WeightedSolver(stack).solve(conf, 0.01)
    e, J = tool.evaluate(conf)
    W = np.diag([2, 2, 2, 0.5, 0.5, 0.5])
    expected = -np.linalg.solve(J.T @ W @ J + 1e-3 * np.eye(6), J.T @ W @ (0.3 * e))
    assert np.allclose(dq, expected, atol=1e-10)
    assert stack.qp.rows == {"tool0": slice(0, 6)}


def test_unknown_backend_names_near_matches(robots):
    robot = robots("ur5")
    with pytest.raises(wbik.UnknownNameError, match="quadprog"):
        wbik.WeightedSolver(wbik.Stack(robot.nv, [wbik.PostureTask(robot)]), "quadprg")
