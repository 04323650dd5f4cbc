"""Constraints: a start outside the limits is recovered, never infeasible."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import wbik
from wbik.loop import run


def test_start_outside_limits_moves_back_into_range(robots):
    robot = robots("panda")
    q = pin.neutral(robot.model)  # joint 4 at 0 rad, above its upper limit of -0.0698
    j4 = robot.model.idx_qs[robot.joint_id("panda_joint4")]
    assert q[j4] > robot.model.upperPositionLimit[j4]
    conf = wbik.Configuration(robot, q)
    hand = wbik.FrameTask(robot, "panda_hand")
    hand.set_target_from_configuration(conf)  # the hand wants to stay: conflicts with limits
    limits = [wbik.ConfigurationLimit(robot), wbik.VelocityLimit(robot)]
    solver = wbik.WeightedSolver(wbik.Stack(robot.nv, [hand], limits))
    record = run(solver, conf, 0.005, 0.5)
    assert record.failures == 0
    j4_path = np.array(record.q)[:, j4]
    assert np.all(np.diff(j4_path) <= 1e-15)  # only ever toward the range
    assert robot.limit_violation(conf.q) == 0.0
    # as fast as the velocity limit allows, no faster
    v4 = robot.velocity_limit[robot.model.idx_vs[robot.joint_id("panda_joint4")]]
    assert np.all(-np.diff(j4_path) <= v4 * 0.005 + 1e-12)


def test_bounds_are_clipped_into_velocity_box(robots):
    robot = robots("ur5")
    conf = wbik.Configuration(robot)
    stack = wbik.Stack(robot.nv, [wbik.PostureTask(robot)],
                       [wbik.ConfigurationLimit(robot, margin=0.1), wbik.VelocityLimit(robot)])
    qp = stack.build(conf, 0.01)
    assert np.all(qp.lb <= 0) and np.all(qp.ub >= 0)
    assert np.allclose(qp.ub, np.minimum(robot.velocity_limit * 0.01, robot.upper - 0.1 - conf.q))


class _Broken:
    name = "broken"

    def __init__(self, result):
        self.result = result

    def solve(self, *args):
        return self.result


def test_failed_solve_gives_zero_step_never_nan(robots):
    robot = robots("ur5")
    conf = wbik.Configuration(robot)
    solver = wbik.WeightedSolver(wbik.Stack(robot.nv, [wbik.PostureTask(robot)]))
    for result in (None, np.full(robot.nv, np.nan)):
        solver.backend = _Broken(result)
        dq = solver.solve(conf, 0.01)
        assert np.array_equal(dq, np.zeros(robot.nv))
        assert not solver.report.ok
    assert solver.failures == 2
