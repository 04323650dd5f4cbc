"""Strict priorities: the seeds' worked examples in closed form, the QP solvers against them,
conflicts, active inequalities, and singularity robustness."""

from __future__ import annotations

import numpy as np
import pytest

import wbik
from wbik.solvers import damped_pinv, nullspace_projector, prioritized, weighted_pinv

Q_SEEDS = np.array([np.pi / 6, np.pi / 3, np.pi / 3])
W1 = np.array([1.0, 1.0])  # desired end-effector velocity (x, y)
J2 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # "joints 1 and 3 do not move"
# The seeds' three examples, from their closed forms (exact to round-off):
SINGLE = [0.06875579483522315, -0.5601613204808203, -0.5945392178984318]
STACKED = [0.16267795723752848, -0.9106836025229592, -0.0813389786187641]
PRIORITIZED = [0.2928203230275511, -1.0082903768654763, -0.14641016151377578]


@pytest.fixture(scope="module")
def planar3():
    robot = wbik.load_robot("planar3")
    conf = wbik.Configuration(robot, Q_SEEDS)
    return robot, conf


def seeds_jacobian():
    s, c = np.sin, np.cos
    q1, q12, q123 = np.cumsum(Q_SEEDS)
    return np.array([[-s(q1) - s(q12) - s(q123), -s(q12) - s(q123), -s(q123)],
                     [c(q1) + c(q12) + c(q123), c(q12) + c(q123), c(q123)]])


def test_closed_forms_give_the_seeds_numbers():
    J1 = seeds_jacobian()
    single = damped_pinv(J1) @ W1  # J^+ w, no damping
    assert np.allclose(single, SINGLE, atol=1e-14) and np.allclose(J1 @ single, W1)
    stacked = damped_pinv(np.vstack([J1, J2])) @ np.concatenate([W1, [0, 0]])
    assert np.allclose(stacked, STACKED, atol=1e-14)
    N1 = nullspace_projector(J1)
    assert np.allclose(J1 @ N1, 0, atol=1e-14)
    by_hand = single + N1 @ damped_pinv(J2 @ N1) @ (np.zeros(2) - J2 @ single)
    assert np.allclose(by_hand, PRIORITIZED, atol=1e-14)
    assert np.allclose(prioritized([(J1, W1), (J2, np.zeros(2))]), PRIORITIZED, atol=1e-14)
    assert np.allclose(J1 @ by_hand, W1)  # the first task is exact, the second what is left


def test_damped_and_weighted_pseudo_inverses():
    J1, lam = seeds_jacobian(), 0.1
    closed = J1.T @ np.linalg.inv(J1 @ J1.T + lam**2 * np.eye(2))
    assert np.allclose(damped_pinv(J1, lam), closed, atol=1e-14)
    C, W = np.diag([2.0, 3.0]), np.diag([1.0, 0.5, 0.25])
    woodbury = np.linalg.inv(W) @ J1.T @ np.linalg.inv(J1 @ np.linalg.inv(W) @ J1.T
                                                      + np.linalg.inv(C))
    assert np.allclose(weighted_pinv(J1, C, W), woodbury, atol=1e-13)


def velocity_tasks(robot, conf, priorities):
    """The seeds' tasks as wbik tasks over one tick of dt = 1, gain 1: the residual -w."""
    ee = wbik.PositionTask(robot, "ee", priority=priorities[0], name="ee")
    ee.set_target(ee.point(conf) + np.array([*W1, 0.0]))  # e = -w, J dq = w
    still = wbik.PostureTask(robot, weight=[1.0, 0.0, 1.0], priority=priorities[1],
                             name="still")
    still.set_target_from_configuration(conf)  # e = 0: J2 dq = 0
    return [ee, still]


@pytest.mark.parametrize("backend", ["daqp", "proxsuite"])
def test_qp_solvers_agree_with_closed_forms(planar3, backend):
    robot, conf = planar3
    (ee, _) = tasks = velocity_tasks(robot, conf, (0, 0))
    if backend == "daqp":  # the minimum-norm step of a rank-deficient QP: proxqp, a
        # proximal method, stops at another minimiser once the KKT residual is below eps
        single = wbik.WeightedSolver(wbik.Stack(3, [ee], regularization=1e-14), backend)
        assert np.allclose(single.solve(conf, 1.0), SINGLE, atol=1e-8)
    stacked = wbik.WeightedSolver(wbik.Stack(3, tasks, regularization=1e-14), backend)
    assert np.allclose(stacked.solve(conf, 1.0), STACKED, atol=1e-8)
    tasks = velocity_tasks(robot, conf, (0, 1))
    stack = wbik.Stack(3, tasks, regularization=1e-14)
    assert np.allclose(wbik.HierarchicalSolver(stack, backend).solve(conf, 1.0), PRIORITIZED,
                       atol=1e-8)
    assert np.allclose(wbik.ClassicalSolver(stack, damping=0.0).solve(conf, 1.0), PRIORITIZED,
                       atol=1e-12)


def test_single_level_is_exactly_the_weighted_step(robots):
    robot = robots("talos")
    conf = wbik.Configuration(robot)
    tasks = [wbik.FrameTask(robot, "left_foot"), wbik.ComTask(robot),
             wbik.FrameTask(robot, "left_hand"), wbik.PostureTask(robot, weight=1e-3)]
    for t in tasks:
        t.set_target_from_configuration(conf)
    tasks[2].target.translation += [0.1, 0.1, 0.1]
    limits = [wbik.ConfigurationLimit(robot), wbik.VelocityLimit(robot)]
    stack = wbik.Stack(robot.nv, tasks, limits)
    weighted = wbik.WeightedSolver(stack).solve(conf, 0.005)
    hierarchical = wbik.HierarchicalSolver(stack).solve(conf, 0.005)
    assert np.array_equal(weighted, hierarchical)


def panda_conflict(robots, with_low):
    robot = robots("panda")
    conf = wbik.Configuration(robot)
    hand = wbik.PositionTask(robot, "panda_hand", priority=0)
    hand.set_target(hand.point(conf) + [0.05, -0.05, 0.05])
    tasks = [hand]
    if with_low:
        posture = wbik.PostureTask(robot, priority=1)
        posture.set_target(robot.q0 + 0.5)  # pulls every joint away: conflicts with the hand
        tasks.append(posture)
    limits = [wbik.ConfigurationLimit(robot), wbik.VelocityLimit(robot)]
    return robot, conf, tasks, wbik.HierarchicalSolver(wbik.Stack(robot.nv, tasks, limits))


def test_conflicting_low_priority_task_leaves_the_high_one_intact(robots):
    robot, conf, (hand,), alone = panda_conflict(robots, False)
    _, _, (hand2, posture), both = panda_conflict(robots, True)
    dq_alone, dq_both = alone.solve(conf, 0.01), both.solve(conf, 0.01)
    e, J = hand.evaluate(conf)
    assert np.allclose(J @ dq_alone, J @ dq_both, atol=1e-9)  # same high-level result
    # ... and the low level still improved, in the high level's null space
    pe, pJ = posture.evaluate(conf)
    assert np.linalg.norm(pJ @ dq_both + pe) < np.linalg.norm(pJ @ dq_alone + pe) - 1e-3
    levels = both.levels()
    assert levels[1].slack < 1e-9 and levels[1].freedom == robot.nv - 3


def test_active_limit_holds_and_high_level_no_worse_than_alone(robots):
    """Joint 4 starts on its upper limit and the hand pulls it further; the posture below
    pulls elsewhere. The limit is never crossed, and at every tick level 0 achieves what it
    achieves with the lower level removed (both solved from the same configuration)."""
    robot = robots("panda")
    j4 = robot.model.idx_qs[robot.joint_id("panda_joint4")]
    v4 = robot.model.idx_vs[robot.joint_id("panda_joint4")]
    q = robot.q0
    q[j4] = robot.model.upperPositionLimit[j4]
    conf = wbik.Configuration(robot, q)
    hand = wbik.FrameTask(robot, "panda_hand", priority=0, gain=0.5)
    hand.set_target_from_configuration(conf)
    hand.target.translation += [0.25, 0.0, 0.25]  # stretch: needs joint 4 past its limit
    posture = wbik.PostureTask(robot, priority=1)
    posture.set_target(robot.q0 - 0.4)
    limits = [wbik.ConfigurationLimit(robot), wbik.VelocityLimit(robot)]
    both = wbik.HierarchicalSolver(wbik.Stack(robot.nv, [hand, posture], limits))
    alone = wbik.HierarchicalSolver(wbik.Stack(robot.nv, [hand], limits))
    active_ticks = 0
    for _ in range(60):
        dq_alone, dq_both = alone.solve(conf, 0.005), both.solve(conf, 0.005)
        A, b = alone.level_stacks[0].least_squares()
        assert np.sum((A @ dq_both + b) ** 2) <= np.sum((A @ dq_alone + b) ** 2) + 1e-12
        active_ticks += v4 in both.levels()[1].active
        conf.integrate(dq_both)
        assert robot.limit_violation(conf.q) == 0.0
    assert active_ticks > 10  # the inequality really was active


def test_near_singularity_the_step_stays_bounded(robots):
    """UR5 stretched (q = 0 is singular); the damped solution obeys |dq| <= |w| / (2 lambda)."""
    robot = robots("ur5")
    conf = wbik.Configuration(robot, robot.posture("neutral"))
    tool = wbik.FrameTask(robot, "tool0", gain=1.0)
    tool.set_target_from_configuration(conf)
    tool.target.translation += [0.3, 0.0, 0.0]  # along the stretched arm
    e, J = tool.evaluate(conf)
    assert np.linalg.svd(J, compute_uv=False)[-1] < 1e-6  # truly singular
    lam = 0.05
    dq = wbik.ClassicalSolver(wbik.Stack(robot.nv, [tool]), damping=lam).solve(conf, 0.01)
    assert np.linalg.norm(dq) <= np.linalg.norm(e) / (2 * lam) + 1e-12
    damped = wbik.Stack(robot.nv, [tool, wbik.DampingTask(robot, weight=lam**2)],
                        regularization=0.0)
    dq_qp = wbik.WeightedSolver(damped).solve(conf, 0.01)
    assert np.allclose(dq_qp, dq, atol=1e-8)  # the QP with damping is the same DLS step


def test_summary_reports_conditioning_and_levels(tmp_path):
    import json
    import subprocess
    import sys

    from wbik.resources import data_dir

    out = tmp_path / "s.json"
    subprocess.run([sys.executable, "-m", "wbik", "run",
                    str(data_dir("configs") / "talos_priorities.yaml"), "--summary", str(out),
                    "--quiet", "--duration", "2"], check=True)
    s = json.loads(out.read_text())
    assert [lv["priority"] for lv in s["levels"]] == [0, 1, 2]
    assert s["ticks_with_slack"] == 0
    for foot in ("left_foot", "right_foot"):
        assert s["tasks"][foot]["max_position_error"] < 1e-6
        assert s["tasks"][foot]["min_singular_value"] > 0
    assert s["levels"][0]["max_residual"] < 1e-9  # feet and CoM exact


def test_recorded_conditioning_matches_the_singular_values(robots):
    from wbik.loop import conditioning

    for name, frame, q in (("talos", "left_hand", None), ("ur5", "tool0", "neutral")):
        robot = robots(name)
        conf = wbik.Configuration(robot, robot.posture(q) if q else None)
        task = wbik.FrameTask(robot, frame)
        s = np.linalg.svd(task.evaluate(conf)[1], compute_uv=False)
        smallest, manipulability = conditioning(task, conf)
        assert abs(smallest - s[-1]) < 1e-7 and abs(manipulability - np.prod(s)) < 1e-7


def _talos_hands_through_each_other(widen: bool, monkeypatch):
    """TALOS's hands driven through each other (feet and CoM at level 0, hands at 1,
    posture at 2) under self-collision avoidance, 150 ticks: (ticks the kernel's levels
    failed, stated level QPs that failed (then solved on the firm rows or in elastic mode),
    worst distance of a level's step outside a row of the level below, the solver)."""
    import pinocchio as pin

    import wbik.solvers.elastic as elastic
    import wbik.solvers.hierarchical as hierarchical

    robot = wbik.load_robot("talos")
    if not widen:
        monkeypatch.setattr(hierarchical, "relax_to", lambda rows, dq: rows)
    hands = [wbik.FrameTask(robot, f, 1.0, 0.0, priority=1)
             for f in ("gripper_left_base_link", "gripper_right_base_link")]
    tasks = [*hands, *(wbik.FrameTask(robot, f, 1e4, 1e4) for f in ("left_sole_link",
                                                                      "right_sole_link")),
             wbik.ComTask(robot, 10.0), wbik.PostureTask(robot, 1e-4, priority=2)]
    scene = wbik.CollisionScene(robot, safety_distance=0.01, influence_distance=0.05)
    stack = wbik.Stack(robot.nv, tasks, [wbik.ConfigurationLimit(robot),
                                         wbik.VelocityLimit(robot),
                                         wbik.CollisionAvoidance(scene)])
    solver = wbik.HierarchicalSolver(stack)
    failed, outside, unstated = [], [0.0], []
    compiled, level = solver._solve_compiled, solver._solve_level

    def kernel_levels(conf, dt, rows):
        ok = compiled(conf, dt, rows)
        failed.append(not ok)
        if ok and rows is not None:  # (the kernel's levels' steps, against the rows)
            for x in solver._steps[:-1]:
                outside.append(float(np.max(rows.l - rows.C @ x, initial=0.0)))
        return ok

    def python_level(qp, rows, E, dq):
        if E is not None and rows is not None:
            outside.append(float(np.max(rows.l - rows.C @ dq, initial=0.0)))
        return level(qp, rows, E, dq)

    monkeypatch.setattr(solver, "_solve_compiled", kernel_levels)
    monkeypatch.setattr(solver, "_solve_level", python_level)
    original = elastic.firm_rows  # (asked for only when the stated QP failed)
    monkeypatch.setattr(elastic, "firm_rows", lambda *a: unstated.append(1) or original(*a))
    conf = wbik.Configuration(robot)
    for t in tasks:
        t.set_target_from_configuration(conf)
    start = [h.target.translation.copy() for h in hands]
    for k in range(150):
        s = min(1.0, k / 200)
        s = s**3 * (10 - 15 * s + 6 * s**2)
        for h, p0, side in zip(hands, start, (-1, 1)):
            h.set_target(pin.SE3(h.target.rotation, p0 + s * np.array([-0.05, 0.6 * side, 0])))
        solver.step(conf, 0.01)
        assert solver.report.ok
    return sum(failed), len(unstated), max(outside), solver


@pytest.mark.parametrize("compiled", [True, False])
def test_a_lower_level_keeps_the_step_of_the_level_above_feasible(monkeypatch, compiled):
    """A level's step ends slightly outside a collision row it holds (daqp's tolerance);
    below it, with the rest fixed by the levels above, no step is left, and the level's QP
    fails (elastic mode, up to 0.6 s a tick, or the level dropped). With the rows widened to
    hold that step, every level solves as stated (the twin without: some do not)."""
    if compiled and wbik.kernel._KERNEL is None:
        pytest.skip(f"kernel {wbik.kernel._MISSING}")
    monkeypatch.setenv("WBIK_KERNEL", "1" if compiled else "0")
    failed, unstated, outside, solver = _talos_hands_through_each_other(True, monkeypatch)
    assert (solver._compiled is not None) == compiled
    assert outside > 0.0  # (the premise: steps do end outside)
    assert failed == 0 and unstated == 0
    if not compiled:
        assert all(status == "solved" for status, _, _ in solver._trace)
        _, unstated, _, _ = _talos_hands_through_each_other(False, monkeypatch)
        assert unstated > 0
