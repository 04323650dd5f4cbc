"""Equality rows eliminated before daqp (solvers/nullspace.py, the kernel's Daqp.reduced):
the same minimiser as daqp given the rows, on random QPs and on TALOS's contact QPs."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbik
from wbik import kernel
from wbik.solvers.backends import DaqpBackend
from wbik.solvers.nullspace import RANK_TOLERANCE, reduced_solve

SETTINGS = (1e-10, -1.0)  # DaqpBackend's defaults
paths = [False] + ([True] if kernel.calls_daqp() else [])


def eliminated(compiled: bool, H, g, lb, ub, C, l, u, E, f):
    if compiled:
        return kernel.compiled_daqp(*SETTINGS).reduced(H, g, lb, ub, C, l, u, E, f,
                                                       RANK_TOLERANCE)
    return reduced_solve(kernel.python_daqp(*SETTINGS), H, g, lb, ub, C, l, u, E, f)


def as_rows(H, g, lb, ub, C, l, u, E, f):
    """The minimiser with the equalities given to daqp as rows (sense 5)."""
    n = len(g)
    sense = np.zeros(n + len(C) + len(E), dtype=np.intc)
    sense[n + len(C):] = 5
    return kernel.python_daqp(*SETTINGS)(H, g, np.vstack([C, E]), np.concatenate([ub, u, f]),
                                         np.concatenate([lb, l, f]), sense)


def random_qp(rng, n, involved, m, mc):
    """A strictly convex QP whose m equality rows involve only the first ``involved``
    coordinates (shuffled), with mc general rows and a box that holds x = 0."""
    M = rng.normal(size=(n, n))
    H, g = M @ M.T + 0.1 * np.eye(n), rng.normal(size=n)
    columns = rng.permutation(n)[:involved]
    E = np.zeros((m, n))
    E[:, columns] = rng.normal(size=(m, involved))
    f = E @ rng.uniform(-0.05, 0.05, n)  # a point inside the box satisfies the rows
    C = rng.normal(size=(mc, n))
    l, u = -rng.uniform(0.05, 1.0, mc), rng.uniform(0.05, 1.0, mc)
    lb, ub = -rng.uniform(0.1, 0.5, n), rng.uniform(0.1, 0.5, n)
    return H, g, lb, ub, C, l, u, E, f


@pytest.mark.parametrize("compiled", paths)
@pytest.mark.parametrize("shape", [(38, 18, 12, 4), (38, 38, 27, 0), (10, 4, 1, 3),
                                   (6, 6, 5, 2)])
def test_eliminating_the_equalities_keeps_the_minimiser(compiled, shape):
    rng = np.random.default_rng(sum(shape))
    for _ in range(20):
        qp = random_qp(rng, *shape)
        H, g, lb, ub, C, l, u, E, f = qp
        x, reference = eliminated(compiled, *qp), as_rows(*qp)
        assert reference is not None and x is not None
        assert np.max(np.abs(x - reference)) < 1e-9
        assert np.max(np.abs(E @ x - f)) < 1e-12
        assert np.min(np.concatenate([x - lb, ub - x, C @ x - l, u - C @ x])) > -1e-9
        if compiled:  # the kernel's elimination and the Python path's agree to round-off
            assert np.max(np.abs(x - eliminated(False, *qp))) < 1e-12


@pytest.mark.parametrize("compiled", paths)
def test_dependent_or_all_fixing_rows_are_left_to_daqp(compiled):
    """None (the caller passes the rows to daqp) where the rows are dependent or leave no
    freedom on the coordinates they involve."""
    rng = np.random.default_rng(3)
    H, g, lb, ub, C, l, u, E, f = random_qp(rng, 12, 6, 3, 2)
    dependent = np.vstack([E, 2 * E[:1]]), np.concatenate([f, 2 * f[:1]])
    assert eliminated(compiled, H, g, lb, ub, C, l, u, *dependent) is None
    fixing = np.zeros((2, 12)), np.zeros(2)
    fixing[0][0, 3] = fixing[0][1, 7] = 1.0  # x_3 = x_7 = 0: nothing left to eliminate for
    assert eliminated(compiled, H, g, lb, ub, C, l, u, *fixing) is None
    backend = DaqpBackend()  # ... and the back end still solves both
    for E_, f_ in (dependent, fixing):
        x = backend.solve(H, g, lb, ub, C, l, u, E_, f_)
        assert x is not None and np.max(np.abs(E_ @ x - f_)) < 1e-9


@pytest.mark.parametrize("compiled", paths)
def test_talos_contact_qps_solve_as_with_the_rows(monkeypatch, compiled):
    """TALOS with both soles as contacts and the support polygon, along a reach: each tick's
    QP solved by the back end (the contacts eliminated) as daqp solves it with the rows."""
    monkeypatch.setenv("WBIK_KERNEL", "1" if compiled else "0")
    robot = wbik.load_robot("talos")
    conf = wbik.Configuration(robot)
    contacts = [wbik.Contact(robot, f) for f in ("left_sole_link", "right_sole_link")]
    hand = wbik.FrameTask(robot, "gripper_left_base_link", 10.0, 1.0)
    tasks = [hand, wbik.PostureTask(robot, 1e-2)]
    for t in tasks:
        t.set_target_from_configuration(conf)
    stack = wbik.Stack(robot.nv, tasks, [wbik.ConfigurationLimit(robot),
                                         wbik.VelocityLimit(robot), *contacts,
                                         wbik.SupportPolygon(contacts)])
    solver = wbik.WeightedSolver(stack)
    start = hand.target.copy()
    for k in range(30):
        hand.set_target(pin.SE3(start.rotation, start.translation + [0.02 * k, 0.0, -0.01 * k]))
        qp = stack.build(conf, 0.01)
        rows = qp.constraints
        assert len(rows.E) == 12
        args = qp.H, qp.g, qp.lb, qp.ub, rows.C, rows.l, rows.u, rows.E, rows.f
        x, reference = eliminated(compiled, *args), as_rows(*args)
        assert x is not None and np.max(np.abs(x - reference)) < 1e-9
        assert np.array_equal(solver.backend.solve(*args), x)  # what the solver takes
        conf.integrate(solver.solve(conf, 0.01))
    assert solver.failures == 0
