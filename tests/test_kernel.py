"""The compiled kernel against the Python reference path: the same QP, the same runs.

Every test builds the same stack twice, with the kernel (where it is built) and with it
switched off (WBIK_KERNEL=0), and compares; the kernel's own status and fallback are checked
too.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

import wbik
from wbik import kernel
from wbik.config.build import build_setup
from wbik.config.load import read_config
from wbik.loop import run_setup
from wbik.resources import data_dir

from conftest import random_configuration, self_distances

needs_kernel = pytest.mark.skipif(kernel._KERNEL is None, reason=f"kernel {kernel._MISSING}")


def on_path(monkeypatch, compiled: bool, make):
    """make() with the kernel on or off; checks the path taken."""
    monkeypatch.setenv("WBIK_KERNEL", "1" if compiled else "0")
    return make()


def every_task(robot, frames, rng):
    """One task of each kind on the robot's frames, at random targets, with moving targets
    (a feed-forward velocity) on some: the compiled kinds and a few Python-only ones."""
    a, b, c = frames
    tasks = [
        wbik.FrameTask(robot, a, position_weight=[1, 2, 3], orientation_weight=0.5, gain=0.7),
        wbik.PositionTask(robot, b, offset=(0.05, -0.02, 0.1), weight=2.0, name="point"),
        wbik.OrientationTask(robot, c, weight=[3, 1, 2], gain=0.4, name="turn"),
        wbik.ComTask(robot, weight=4.0, axes="xz"),
        wbik.RelativeFrameTask(robot, a, c, name="relative"),  # Python-only, stacked beside
        wbik.VectorTask(robot, b, [0, 0, 1], name="axis"),
        wbik.PostureTask(robot, weight=1e-2),
        wbik.DampingTask(robot, weight=1e-3),
    ]
    conf = wbik.Configuration(robot)
    for t in tasks:
        t.set_target_from_configuration(conf)
    tasks[0].set_target(pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3)))
    tasks[1].set_target(rng.normal(size=3))
    tasks[2].set_target(pin.exp3(rng.normal(size=3)))
    tasks[3].set_target(rng.normal(size=3))
    tasks[0].feedforward = rng.normal(size=6)
    tasks[3].feedforward = rng.normal(size=2)
    return tasks


ROBOTS = {  # robot: frames for the pose, position and orientation tasks
    "panda": ("panda_hand", "panda_link5", "panda_link7"),
    "talos": ("gripper_left_base_link", "leg_right_sole_fix_joint", "torso_2_link"),
    # continuous wheel joints and a planar base: nq != nv and unit-complex coordinates
    "tiago": ("arm_tool_link", "wheel_left_link", "head_2_link"),
}


def load(name):
    return wbik.load_robot(name, mobile_base=name == "tiago")


@needs_kernel
@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_the_kernels_qp_equals_the_python_qp(monkeypatch, name):
    """A, b, H, g and the box (position limits with a margin, velocity limits)."""
    robot = load(name)
    rng = np.random.default_rng(7)
    qps = {}
    for compiled in (True, False):
        tasks = every_task(robot, ROBOTS[name], np.random.default_rng(1))
        limits = [wbik.ConfigurationLimit(robot, margin=0.01), wbik.VelocityLimit(robot)]
        stack = on_path(monkeypatch, compiled,
                        lambda: wbik.Stack(robot.nv, tasks, limits))  # noqa: B023
        assert (stack._kernel is not None) == compiled
        assert stack._python_bounds != compiled  # (the joint box: the kernel's too)
        conf = wbik.Configuration(robot)
        qps[compiled] = []
        for k, q in enumerate([random_configuration(robot, rng) for _ in range(5)]):
            conf.update(q)
            qp = stack.build(conf, 0.01 if k < 3 else 0.002)  # (a new dt: new rate bounds)
            qps[compiled].append([a.copy() for a in (qp.A, qp.b, qp.H, qp.g, qp.lb, qp.ub)])
        rng = np.random.default_rng(7)  # the same configurations on the other path
    for ours, reference in zip(qps[True], qps[False]):
        for x, ref, what in zip(ours[:4], reference[:4], ("A", "b", "H", "g")):
            scale = max(1.0, np.max(np.abs(ref)))
            assert np.max(np.abs(x - ref)) <= 1e-12 * scale, (name, what)
        for x, ref in zip(ours[4:], reference[4:]):  # the box: the same operations, exactly
            assert np.array_equal(x, ref) and np.sum(np.abs(ref) < 1.0) >= 6, name


@needs_kernel
def test_a_task_target_changed_in_place_is_read_at_each_build(monkeypatch, robots):
    """The kernel reads the task's target at every build (no copy kept)."""
    robot = robots("panda")
    hand = wbik.FrameTask(robot, "panda_hand")
    stack = on_path(monkeypatch, True, lambda: wbik.Stack(robot.nv, [hand]))
    conf = wbik.Configuration(robot)
    hand.set_target_from_configuration(conf)
    assert np.allclose(stack.build(conf, 0.01).b, 0.0)
    hand.target.translation = hand.target.translation + np.array([0.0, 0.0, 0.1])
    e, _ = hand.evaluate(conf)
    assert np.allclose(stack.build(conf, 0.01).b, e) and np.linalg.norm(e) > 0.05


@needs_kernel
@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_converged_ik_evaluates_the_same_rows_on_both_paths(monkeypatch, name):
    """IKSolver's evaluation at an iterate (the kinematics pass and every target's raw
    residual and Jacobian) on both paths, compiled targets and a Python-only one together."""
    robot = load(name)
    rows = {}
    for compiled in (True, False):
        tasks = [t for t in every_task(robot, ROBOTS[name], np.random.default_rng(1))
                 if t.selection is None]  # (IK's targets: no posture or damping)
        solver = on_path(monkeypatch, compiled, lambda: wbik.IKSolver(robot, tasks))  # noqa: B023
        residual = solver._buffers[0]
        assert (residual.rows is not None) == compiled
        rng = np.random.default_rng(3)
        rows[compiled] = []
        for _ in range(5):
            residual.evaluate(solver.conf, random_configuration(robot, rng))
            rows[compiled].append((residual.e.copy(), residual.J.copy(), residual.cost))
    for (e, J, cost), (e_ref, J_ref, cost_ref) in zip(rows[True], rows[False]):
        assert np.max(np.abs(e - e_ref)) <= 1e-12 * max(1.0, np.max(np.abs(e_ref)))
        assert np.max(np.abs(J - J_ref)) <= 1e-12 * max(1.0, np.max(np.abs(J_ref)))
        assert abs(cost - cost_ref) <= 1e-12 * max(1.0, cost_ref)


@needs_kernel
@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_a_frame_tasks_errors_are_the_same_on_both_paths(monkeypatch, name):
    """FrameTask.errors (IK's convergence test, the run summary's errors) at random
    configurations and targets, against the Python path's numbers."""
    robot, frame = load(name), ROBOTS[name][0]
    tasks = {compiled: on_path(monkeypatch, compiled,
                               lambda: wbik.FrameTask(robot, frame))  # noqa: B023
             for compiled in (True, False)}
    assert tasks[True]._compiled and not tasks[False]._compiled
    conf, rng = wbik.Configuration(robot), np.random.default_rng(4)
    for _ in range(20):
        target = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))
        conf.update(random_configuration(robot, rng))
        errors = {}
        for compiled, task in tasks.items():
            task.set_target(target)
            errors[compiled] = task.errors(conf)
        assert errors[True].keys() == errors[False].keys()
        for key, value in errors[False].items():
            assert value > 0 and abs(errors[True][key] - value) <= 1e-12 * max(1.0, value)
    task = tasks[True]
    task.set_target(conf.frame_pose(task.frame_id))  # at its target: errors 0 to round-off
    assert max(task.errors(conf).values()) < 1e-12


@needs_kernel
def test_converged_ik_solves_alike_on_both_paths(monkeypatch, robots):
    """The same targets and seeds (numerical path): the same solutions."""
    robot = robots("panda")
    rng = np.random.default_rng(5)
    for _ in range(10):
        q_goal = random_configuration(robot, rng)
        goal = wbik.Configuration(robot, q_goal).frame_pose(robot.frame_id("panda_hand"))
        results = []
        for compiled in (True, False):
            monkeypatch.setenv("WBIK_KERNEL", "1" if compiled else "0")
            results.append(wbik.solve_ik(robot, {"panda_hand": goal}, analytic=False,
                                         time_budget=1.0, seed=1))
        assert results[0].converged and results[1].converged
        assert np.max(np.abs(results[0].q - results[1].q)) <= 1e-9


@needs_kernel
@pytest.mark.parametrize("name, weights", [("panda", (1.0, 1.0)), ("talos", (4.0, 0.25))])
def test_converged_ik_steps_are_the_same_on_both_paths(monkeypatch, name, weights):
    """A step inside the joint box (H, g, the box around q, daqp) in one kernel call: the
    Python path's step to 1e-12, unit weights or not, at iterates on and off the limits."""
    robot = load(name)
    frame = ROBOTS[name][0]
    task = wbik.FrameTask(robot, frame, *weights)
    solver = on_path(monkeypatch, True, lambda: wbik.IKSolver(robot, [task]))
    assert solver._compiled_step is not None
    rng, current, limited = np.random.default_rng(8), solver._buffers[0], 0
    for _ in range(20):
        q_goal = random_configuration(robot, rng)
        task.set_target(wbik.Configuration(robot, q_goal).frame_pose(task.frame_id))
        q = random_configuration(robot, rng)
        current.evaluate(solver.conf, q)
        mu = float(rng.uniform(1e-6, 1e-1))
        ours = solver._step(q, current, mu)
        compiled, solver._compiled_step = solver._compiled_step, None
        reference = solver._step(q, current, mu)
        solver._compiled_step = compiled
        assert np.max(np.abs(ours - reference)) <= 1e-12 * max(1.0, np.max(np.abs(reference)))
        limited += int(np.any(np.isclose(ours, solver._hi) | np.isclose(ours, solver._lo)))
    assert limited >= 3


@needs_kernel
@pytest.mark.parametrize("name, frame, kind", [("talos", "left_sole_link", "surface"),
                                               ("solo12", "FL_FOOT", "point")])
def test_contact_rows_and_the_step_end_check_are_the_same_on_both_paths(monkeypatch, name,
                                                                       frame, kind):
    """A contact's residual and Jacobian (near its pose, where Jlog6 is left out, and far),
    and how far a step would leave it off: compiled and Python."""
    robot = wbik.load_robot(name)
    rng = np.random.default_rng(11)
    contact, check = {}, {}
    for compiled in (True, False):
        monkeypatch.setenv("WBIK_KERNEL", "1" if compiled else "0")
        contact[compiled] = wbik.Contact(robot, frame, kind)
        check[compiled] = wbik.constraints.contact.StepEndCheck([contact[compiled]])
        assert contact[compiled]._compiled == compiled
    conf = wbik.Configuration(robot)
    for c in contact.values():
        c.update(0.0)
        c.sync(conf)  # held where the start puts it
    for scale in (1e-9, 1e-3, 1.0):  # a nudge off the pose below JLOG_IDENTITY, then beyond
        q = random_configuration(robot, rng)
        q = pin.interpolate(robot.model, robot.q0, q, scale)
        conf.update(q)
        dq = rng.normal(size=robot.nv) * 1e-3
        out = {}
        for compiled in (True, False):
            J = np.zeros((contact[compiled].dim, robot.nv))
            e = contact[compiled].residual(conf, J)
            c = contact[compiled]
            holding = [c]
            worst = (kernel.compiled.step_end_error(robot.model, check[compiled]._trial.data,
                                                    conf.q, dq, [c.frame_id], [c.pose],
                                                    [kind == "surface"])
                     if compiled else check[compiled]._step_end_worst(
                         holding, pin.integrate(robot.model, conf.q, dq)))
            out[compiled] = (e, J, worst)
        for x, ref in zip(out[True], out[False]):
            assert np.max(np.abs(np.asarray(x) - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref)))


@needs_kernel
def test_contact_and_polygon_rows_are_the_same_on_both_paths(monkeypatch):
    """TALOS's soles as contacts and their support polygon, along small steps: each tick's
    contact rows (with the drift term once a prediction is held, and after a step-end
    correction) and polygon rows, compiled and Python."""
    robot = wbik.load_robot("talos")
    rng = np.random.default_rng(5)
    made = {}
    for compiled in (True, False):
        monkeypatch.setenv("WBIK_KERNEL", "1" if compiled else "0")
        contacts = [wbik.Contact(robot, f) for f in ("left_sole_link", "right_sole_link")]
        made[compiled] = contacts, wbik.SupportPolygon(contacts)
        assert made[compiled][1]._compiled == compiled == contacts[0]._compiled
    conf = wbik.Configuration(robot)
    q = conf.q.copy()
    for tick in range(4):
        rows = {}
        for compiled, (contacts, polygon) in made.items():
            if tick == 2:  # as StepEndCheck does after projecting a step back
                contacts[0].corrected(np.full(6, 1e-7))
            rows[compiled] = [np.array(x) for c in contacts for x in c.rows(conf, 0.01)]
            rows[compiled] += [np.array(x) for x in polygon.rows(conf, 0.01)]
        assert tick == 0 or made[True][0][0]._has_predicted
        for x, ref in zip(rows[True], rows[False]):
            assert x.shape == ref.shape
            assert np.max(np.abs(x - ref), initial=0.0) <= 1e-12 * max(1.0, np.max(np.abs(ref)))
        q = pin.integrate(robot.model, q, rng.normal(size=robot.nv) * 1e-6)  # drift < cap
        conf.update(q)


@pytest.mark.parametrize("compiled", [True, False])
def test_a_pose_target_is_checked_alike_on_both_paths(monkeypatch, robots, compiled):
    """A rigid SE3 is taken as a copy; a scaled, NaN or far-off one is the same WbikError."""
    monkeypatch.setenv("WBIK_KERNEL", "1" if compiled else "0")
    robot = robots("panda")
    for task in (wbik.FrameTask(robot, "panda_hand"),
                 wbik.RelativeFrameTask(robot, "panda_hand", "panda_link0")):
        assert task._compiled == (compiled and kernel.compiled is not None)
        pose = pin.SE3(pin.exp3(np.array([0.1, -0.2, 0.3])), np.array([0.4, 0.0, 0.5]))
        task.set_target(pose)
        assert task.target is not pose and task.target.isApprox(pose, 0.0)
        for bad, message in [(pin.SE3(2.0 * np.eye(3), np.zeros(3)), "orthonormal"),
                             (pin.SE3(np.eye(3), np.array([np.nan, 0.0, 0.0])), "finite"),
                             (pin.SE3(np.eye(3), np.array([1e300, 0.0, 0.0])), "magnitude"),
                             (None, "a pose is an SE3")]:
            with pytest.raises(wbik.WbikError, match=message):
                task.set_target(bad)


# Whole runs of example stacks on both paths: weighted, hierarchical, classical, moving
# targets, collisions, contacts and the support polygon, point contacts, a mobile base (its
# first 0.2 s: see below why not all of it).
RUNS = {"talos_priorities.yaml": None, "panda_classical.yaml": None,
        "ur5_task_interpolation.yaml": None, "panda_obstacle.yaml": None,
        "talos_squat.yaml": None, "solo12_body.yaml": None, "tiago_base_reach.yaml": 0.2}


def run_config(name, compiled, monkeypatch, duration=None, nudge=0.0):
    """q per tick of an example stack on one path; ``nudge`` (rad or m) moves one start
    coordinate."""
    monkeypatch.setenv("WBIK_KERNEL", "1" if compiled else "0")
    cfg, src = read_config(data_dir("configs") / name)
    if duration is not None:
        cfg.duration = duration
    setup = build_setup(cfg, src)
    assert (setup.solver.stack._kernel is not None) == compiled
    if nudge:
        q = setup.configuration.q.copy()
        q[len(q) // 2] += nudge
        setup.configuration.update(q)
    return np.array(run_setup(setup).q)


@needs_kernel
@pytest.mark.parametrize("name", sorted(RUNS))
def test_whole_runs_give_the_same_trajectory_on_both_paths(monkeypatch, name):
    ours = run_config(name, True, monkeypatch, RUNS[name])
    reference = run_config(name, False, monkeypatch, RUNS[name])
    assert ours.shape == reference.shape and len(ours) > 10
    assert np.max(np.abs(ours - reference)) <= 1e-10, name


@needs_kernel
def test_a_run_sensitive_to_round_off_departs_no_more_than_round_off_moves_it(monkeypatch):
    """A redundant stack with a light posture (1e-5) amplifies any round-off: the Python
    path itself ends millimetres away when one start coordinate moves by 1e-15 rad (and
    departs by ~1e-10 within 20 ticks). There the kernel (whose sums round differently from
    numpy's BLAS) stays within 1e-10 of the Python path for the first ticks, departs over the
    first 20 no more than that nudge does (to a factor), and ends no further from it than the
    nudge moves the Python path."""
    name = "talos_dual_arm.yaml"
    ours = run_config(name, True, monkeypatch)
    reference = run_config(name, False, monkeypatch)
    nudged = run_config(name, False, monkeypatch, nudge=1e-15)
    sensitivity = np.max(np.abs(nudged - reference))
    assert sensitivity > 1e-6  # (the premise: the run does amplify round-off)
    assert np.max(np.abs(ours[:10] - reference[:10])) <= 1e-10
    assert np.max(np.abs(ours[:20] - reference[:20])) <= \
        10 * np.max(np.abs(nudged[:20] - reference[:20]))
    assert np.max(np.abs(ours - reference)) <= 10 * sensitivity


def random_qp(rng, n, rows, equalities, box=True):
    """A strictly convex QP in daqp.solve's arguments (H, g, A, upper, lower, sense)."""
    M = rng.normal(size=(n, n))
    H, g = M @ M.T + 0.1 * np.eye(n), rng.normal(size=n)
    A = rng.normal(size=(rows, n))
    ms = n if box else 0
    lower = -rng.uniform(0.01, 1.0, ms + rows)
    upper = rng.uniform(0.01, 1.0, ms + rows)
    sense = np.zeros(ms + rows, dtype=np.intc)
    if equalities:
        sense[-equalities:] = 5
        upper[-equalities:] = lower[-equalities:] = rng.normal(scale=0.1, size=equalities)
    return H, g, A, upper, lower, sense


@needs_kernel
@pytest.mark.parametrize("shape", [(6, 0, 0, True), (38, 0, 0, True), (12, 8, 0, True),
                                   (38, 12, 12, True), (7, 5, 2, False)])
@pytest.mark.parametrize("settings", [(1e-10, -1.0), (1e-10, -1e-6)])
def test_the_kernels_call_of_daqp_gives_daqps_own_numbers(shape, settings):
    """The kernel calls daqp's C solver itself: bit for bit what daqp.solve returns, at the
    settings wbik uses, and None where daqp fails (an empty box)."""
    assert kernel._DAQP_MISSING == ""
    ours, theirs = kernel.compiled_daqp(*settings), kernel.python_daqp(*settings)
    rng = np.random.default_rng(shape[0] + shape[1])
    for _ in range(20):
        qp = random_qp(rng, *shape)
        x, reference = ours(*qp), theirs(*qp)
        assert reference is not None and np.array_equal(x, reference)
        assert np.min(qp[3] - np.concatenate([x[: len(qp[3]) - len(qp[2])], qp[2] @ x])) > -1e-9
    H, g, A, upper, lower, sense = random_qp(rng, *shape)
    lower[0], upper[0] = 1.0, -1.0  # infeasible
    assert ours(H, g, A, upper, lower, sense) is None is theirs(H, g, A, upper, lower, sense)
    with pytest.raises(ValueError, match="inconsistent shapes"):
        ours(H, g[:-1], A, upper, lower, sense)


@needs_kernel
def test_the_kernel_reads_its_array_arguments_as_numpy_holds_them():
    """A float64 numpy array is read in place; another dtype, a strided view or a 2-D array
    of the right size is read as converted; an array the kernel writes to must be a
    writable, C-contiguous float64 array (a converted copy would lose the writes)."""
    clip = kernel.compiled.clip
    x, lb, ub = np.array([-2.0, 0.5, 3.0]), -np.ones(3), np.ones(3)
    for given in (x, x.astype(np.float32), np.repeat(x, 2)[::2], np.array([-2, 0, 3]),
                  x.reshape(1, 3)):
        out = np.empty(3)
        assert clip(given, lb, ub, out)
        assert np.array_equal(out, np.clip(np.asarray(given, dtype=float).ravel(), lb, ub))
    read_only = np.empty(3)
    read_only.flags.writeable = False
    for out in (read_only, np.empty(6)[::2], np.empty(3, np.float32), x.tolist()):
        with pytest.raises(TypeError):
            clip(x, lb, ub, out)
    with pytest.raises(ValueError, match="inconsistent sizes"):
        clip(x, lb, ub, np.empty(4))
    with pytest.raises(TypeError):
        clip(["a", 1, 2], lb, ub, np.empty(3))


def test_another_daqp_is_called_through_python_and_said_so(monkeypatch):
    """The kernel declares daqp 0.11.0's C structs: another daqp version is never called
    from C++ (its structs may differ), only through its Python solve, and the status says
    why."""
    if kernel._KERNEL is None:
        pytest.skip(f"kernel {kernel._MISSING}")
    monkeypatch.setattr(kernel.importlib.metadata, "version", lambda name: "0.12.0")
    why = kernel._bind_daqp(kernel._KERNEL)
    assert "daqp 0.12.0 is installed" in why and "0.11.0" in why
    monkeypatch.setattr(kernel, "_DAQP_MISSING", why)
    assert kernel.compiled_daqp() is None and "daqp through Python" in kernel.status()
    H, g, A, upper, lower, sense = random_qp(np.random.default_rng(3), 6, 0, 0)
    assert kernel.daqp_solver()(H, g, A, upper, lower, sense) is not None

    def unregistered(name):
        raise kernel.importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(kernel.importlib.metadata, "version", unregistered)
    assert "daqp of unknown version is installed" in kernel._bind_daqp(kernel._KERNEL)


@needs_kernel
def test_a_weighted_tick_is_one_kernel_call_where_the_stack_allows_it(monkeypatch, robots):
    """Every task and the box compiled, daqp: build, solve and clip in one call, general rows
    (collisions) included, the same step as building and solving apart; a Python-only task
    or another back end take the separate calls."""
    robot = robots("panda")
    monkeypatch.setenv("WBIK_KERNEL", "1")
    limits = [wbik.ConfigurationLimit(robot), wbik.VelocityLimit(robot)]
    hand = wbik.FrameTask(robot, "panda_hand", 1.0, 1.0)
    obstacle = wbik.Obstacle("ball", "sphere", pin.SE3(np.eye(3), np.array([0.4, 0, 0.5])),
                             radius=0.25)
    avoid = wbik.CollisionAvoidance(wbik.CollisionScene(robot, [obstacle],
                                                        self_collision=False))
    for constraints in (limits, [*limits, avoid]):
        stack = wbik.Stack(robot.nv, [hand, wbik.PostureTask(robot, 1e-3)], constraints)
        one, apart = wbik.WeightedSolver(stack), wbik.WeightedSolver(stack)
        apart._one_call = None
        assert stack.one_call and one._one_call is not None
        conf = wbik.Configuration(robot)
        rng = np.random.default_rng(5)
        rows = relaxed = 0  # (both happen: the ball is within range, or overlaps the arm)
        for _ in range(10):
            conf.update(random_configuration(robot, rng))
            hand.set_target(pin.SE3(np.eye(3), rng.uniform(-0.6, 0.6, 3)))
            dq = one.solve(conf, 0.01)
            lb, ub = stack.qp.lb.copy(), stack.qp.ub.copy()
            rows += 0 if stack.qp.constraints is None else len(stack.qp.constraints.C)
            relaxed += bool(one.report.relaxed)
            # (the same optimum: the kernel starts daqp from the last tick's active rows)
            assert one.report.ok and np.max(np.abs(dq - apart.solve(conf, 0.01))) <= 1e-12
            assert one.report.relaxed.keys() == apart.report.relaxed.keys()
            assert all(abs(v - apart.report.relaxed[k]) <= 1e-12
                       for k, v in one.report.relaxed.items())
            assert np.all(dq >= lb) and np.all(dq <= ub) and np.any(dq == ub) | np.any(dq == lb)
        assert constraints is limits or rows > 0 and relaxed > 0
    look = wbik.LookAtTask(robot, "panda_hand", axis=(0, 0, 1))
    assert not wbik.Stack(robot.nv, [hand, look], limits).one_call
    assert wbik.WeightedSolver(stack, "proxsuite")._one_call is None


def _talos_reach(robot, hierarchical: bool, one_call: bool, ticks: int = 40, lift=None,
                 unreachable: bool = False, step: bool = False):
    """TALOS reaching forward with its right hand on two hard sole contacts (the left lets go
    at ``lift`` s; held 0.5 m up if ``unreachable``): weighted with the support polygon, or
    three levels (CoM, hand, posture). one_call=False: the tick built and solved apart (the
    levels in Python). (q per tick, the solver, relaxed ticks)."""
    left = (0.0, lift, [0.0, 0.1, 0.5] if unreachable else None)
    feet = [wbik.Contact(robot, "left_sole_link", phases=[left]),
            wbik.Contact(robot, "right_sole_link")]
    hand = wbik.FrameTask(robot, "gripper_right_base_link", 10.0, 0.0, priority=1)
    tasks = [wbik.ComTask(robot, 1.0, axes="xy" if hierarchical else "z"), hand,
             wbik.PostureTask(robot, 1e-2, priority=2)]
    polygon = [] if hierarchical else [wbik.SupportPolygon(feet)]
    stack = wbik.Stack(robot.nv, tasks, [wbik.ConfigurationLimit(robot),
                                         wbik.VelocityLimit(robot), *feet, *polygon])
    solver = (wbik.HierarchicalSolver if hierarchical else wbik.WeightedSolver)(stack)
    switch = "_compiled" if hierarchical else "_one_call"
    assert getattr(solver, switch) is not None and (hierarchical or stack._bindable)
    if not one_call:
        setattr(solver, switch, None)
    conf = wbik.Configuration(robot)
    for t in tasks:
        t.set_target_from_configuration(conf)
    start = hand.target.translation.copy()
    out, relaxed = [], 0
    for k in range(ticks):
        t = (k + 1) * 0.01
        hand.set_target(pin.SE3(hand.target.rotation, start + [min(t, 0.4), -0.1 * t, 0.0]))
        for c in feet:
            c.update(t)
        if step:
            solver.step(conf, 0.01)
        else:
            conf.integrate(solver.solve(conf, 0.01))
        assert solver.report.ok
        relaxed += bool(solver.report.relaxed)
        out.append(conf.q.copy())
    assert hierarchical or (stack._bound_key is not None) == one_call
    return np.array(out), solver, relaxed


@needs_kernel
@pytest.mark.parametrize("contacts", [False, True])
def test_a_tick_that_guesses_its_active_bounds_takes_daqps_steps(monkeypatch, robots,
                                                                 contacts):
    """A tick first tries the bounds the last step held (kept only where the KKT conditions
    hold; with contacts, on the QP their equality rows reduce to, its rows all inactive):
    TALOS reaching past its arm's limits on weighted feet, or on hard sole contacts with the
    support polygon, each tick's step equals daqp's (the same stack with the guess off) to
    round-off; the guess decides many ticks, daqp the others (a bound that comes or goes)."""
    robot = robots("talos")
    monkeypatch.setenv("WBIK_KERNEL", "1")
    soles = ("left_sole_link", "right_sole_link")
    hand = wbik.FrameTask(robot, "gripper_right_base_link", 10.0, 1.0)
    feet = [] if contacts else [wbik.FrameTask(robot, f, 100.0, 100.0) for f in soles]
    tasks = [hand, *feet, wbik.ComTask(robot, 1.0, axes="z" if contacts else "xyz"),
             wbik.PostureTask(robot, 1e-3)]
    solvers = {}
    for guess in (True, False):
        held = [wbik.Contact(robot, f) for f in soles] if contacts else []
        polygon = [wbik.SupportPolygon(held, margin=0.02)] if contacts else []
        stack = wbik.Stack(robot.nv, tasks, [wbik.ConfigurationLimit(robot),
                                             wbik.VelocityLimit(robot), *held, *polygon])
        solvers[guess] = wbik.WeightedSolver(stack)
        assert solvers[guess]._one_call is not None
        stack._kernel.guess_active_bounds = guess
    conf = wbik.Configuration(robot)
    for t in tasks:
        t.set_target_from_configuration(conf)
    start, held, worst = hand.target.translation.copy(), 0, 0.0
    # up and out (the support polygon would stop a reach forward before any joint limit)
    away = np.array([0.1, -0.5, 0.6] if contacts else [0.5, -0.3, 0.2])
    for k in range(160):  # 0.6 m or more away in 1 s, then held there
        reach = start + min(1.0, k / 100) * away
        hand.set_target(pin.SE3(hand.target.rotation, reach))
        dq, reference = (solvers[guess].solve(conf, 0.01) for guess in (True, False))
        assert solvers[True].report.ok and solvers[False].report.ok
        worst = max(worst, np.max(np.abs(dq - reference)))
        qp = solvers[True].stack.qp
        held += int(np.any(dq == qp.lb) or np.any(dq == qp.ub))
        conf.integrate(dq)
    guessed = solvers[True].stack._kernel.guessed
    assert solvers[False].stack._kernel.guessed == 0
    assert (10 if contacts else 30) <= guessed < held
    assert worst <= 1e-12


@needs_kernel
@pytest.mark.parametrize("hierarchical", [False, True])
def test_a_collision_tick_started_from_the_last_active_rows_takes_daqps_steps(monkeypatch,
                                                                           robots,
                                                                           hierarchical):
    """The rows (by pair) and bounds the last step held are tried first (the weighted tick:
    kept where the KKT conditions hold), else start daqp (each level's own, in a hierarchy):
    the panda pushing its hand into a wall, each tick's step (after the step check) equals a
    cold daqp's (the same stack, guess and warm start off) to round-off, in far fewer daqp
    iterations; the guess decides most weighted ticks, rows held among them, and some of a
    hierarchy's lower levels."""
    robot = robots("panda")
    monkeypatch.setenv("WBIK_KERNEL", "1")
    wall = wbik.Obstacle("wall", "box", pin.SE3(np.eye(3), np.array([0.52, 0.0, 0.55])),
                         size=[0.04, 0.6, 0.6])
    hand = wbik.FrameTask(robot, "panda_hand", 1.0, 0.1, gain=0.2)
    tasks = [hand, wbik.PostureTask(robot, 1e-4, priority=int(hierarchical))]
    solvers, daqp = {}, {}
    for warm in (True, False):
        scene = wbik.CollisionScene(robot, [wall])
        stack = wbik.Stack(robot.nv, tasks, [wbik.ConfigurationLimit(robot),
                                             wbik.VelocityLimit(robot),
                                             wbik.CollisionAvoidance(scene)])
        if hierarchical:
            solvers[warm] = wbik.HierarchicalSolver(stack)
            daqp[warm] = solvers[warm]._daqp
            assert solvers[warm]._compiled is not None and len(solvers[warm].level_stacks) == 2
            for level in solvers[warm].level_stacks:
                level._kernel.guess_active_bounds = warm
        else:
            solvers[warm] = wbik.WeightedSolver(stack)
            daqp[warm] = solvers[warm]._one_call
            assert daqp[warm] is not None
            stack._kernel.guess_active_bounds = warm
    conf = wbik.Configuration(robot)
    for t in tasks:
        t.set_target_from_configuration(conf)
    hand.set_target(pin.SE3(hand.target.rotation, hand.target.translation + [0.25, 0, 0]))
    worst, active, guessed_with_rows = 0.0, 0, 0
    def guessed():  # (the ticks or levels the guess decided)
        return sum(s._kernel.guessed for s in solvers[True].level_stacks) if hierarchical \
            else solvers[True].stack._kernel.guessed

    for _ in range(300):
        before = guessed()
        dq, reference = (solvers[warm].solve(conf, 0.005) for warm in (True, False))
        assert solvers[True].report.ok and solvers[False].report.ok
        worst = max(worst, np.max(np.abs(dq - reference)))
        rows_held = solvers[True].stack.constraints[-1].active_rows(dq) > 0
        active += rows_held
        guessed_with_rows += rows_held and guessed() > before
        conf.integrate(dq)
    iterations = {warm: daqp[warm].iterations for warm in (True, False)}
    assert active >= 100  # (the premise: the hand holds rows against the wall)
    # (a lower level's QP, its posture weighed 1e-4, amplifies the round-off of the level
    # above: 4e-11 seen)
    assert worst <= (1e-10 if hierarchical else 1e-12)
    assert iterations[True] < (0.75 if hierarchical else 0.5) * iterations[False], iterations
    if not hierarchical:  # (the guess holding rows: their Schur complement)
        assert guessed_with_rows >= 100, guessed_with_rows
    else:  # (the posture level's, on the QP the hand level's rows reduce it to: 31 seen)
        assert guessed() >= 20, guessed()


@needs_kernel
@pytest.mark.parametrize("name, solver_class", [("ur5", wbik.WeightedSolver),
                                                ("talos", wbik.WeightedSolver),
                                                ("ur5", wbik.HierarchicalSolver),
                                                ("talos", wbik.HierarchicalSolver)])
def test_a_step_in_one_kernel_call_is_solve_then_integrate(monkeypatch, robots, name,
                                                           solver_class):
    """solver.step (solve and integrate in one kernel call, a box-only stack; every level
    of a hierarchy in that call) gives exactly solve then conf.integrate: the same q and
    kinematics at every tick, the same steps and reports; a failed tick (a NaN posture
    target) takes the zero step, q unchanged."""
    robot = robots(name)
    monkeypatch.setenv("WBIK_KERNEL", "1")
    frame = "tool0" if name == "ur5" else "gripper_right_base_link"
    hand = wbik.FrameTask(robot, frame, 10.0, 1.0)
    tasks = [hand, wbik.PostureTask(robot, 1e-3, priority=1)]
    runs = []
    for fused in (True, False):
        stack = wbik.Stack(robot.nv, tasks, [wbik.ConfigurationLimit(robot),
                                             wbik.VelocityLimit(robot)])
        solver, conf = solver_class(stack), wbik.Configuration(robot)
        assert conf._integrate is not None
        assert solver._one_step if solver_class is wbik.HierarchicalSolver else \
            solver._one_step is not None
        for t in tasks:
            t.set_target_from_configuration(conf)
        start, out = hand.target.translation.copy(), []
        for k in range(60):
            hand.set_target(pin.SE3(hand.target.rotation,
                                    start + min(1.0, k / 30) * np.array([0.3, -0.3, 0.2])))
            if fused:
                dq = solver.step(conf, 0.01)
                # (the step taken in the kernel, not by the fallback to solve then integrate)
                assert (solver._compiled if solver_class is wbik.HierarchicalSolver else
                        stack._kernel).last_flag > 0
            else:
                dq = solver.solve(conf, 0.01)
                conf.integrate(dq)
            out.append((conf.q.copy(), conf.frame_pose(hand.frame_id).homogeneous, dq,
                        solver.report.ok, solver.report.status))
        runs.append(out)
    for (q, pose, dq, ok, status), (q2, pose2, dq2, ok2, status2) in zip(*runs):
        assert np.array_equal(q, q2) and np.array_equal(pose, pose2) and np.array_equal(dq, dq2)
        assert ok and ok2 and status == status2 == "solved"
    broken = wbik.PostureTask(robot, 1e-3)
    stack = wbik.Stack(robot.nv, [hand, broken], [wbik.ConfigurationLimit(robot)])
    solver, conf = solver_class(stack), wbik.Configuration(robot)
    broken.set_target_from_configuration(conf)
    broken.target[:] = np.nan  # (read at each build: a NaN gradient)
    q0 = conf.q.copy()
    dq = solver.step(conf, 0.01)
    assert not solver.report.ok and solver.failures == 1 and np.array_equal(dq, 0 * dq)
    assert np.array_equal(conf.q, q0)


@needs_kernel
def test_contact_and_polygon_rows_written_by_the_kernel_give_the_same_run(monkeypatch, robots):
    """Contacts and a support polygon: the kernel writes their rows itself each tick (bound
    once per layout, again when the left foot lifts) and checks the step's end, in the same
    call as the build and the solve; the run is the one built and solved apart, also when
    a contact cannot hold (the kernel's solve fails, elastic mode relaxes it)."""
    monkeypatch.setenv("WBIK_KERNEL", "1")
    robot = robots("talos")
    (one, _, relaxed), (apart, _, _) = (_talos_reach(robot, False, c, 60, 0.3)
                                        for c in (True, False))
    assert relaxed == 0 and np.abs(one - apart).max() < 1e-12
    assert np.abs(one[-1] - one[0]).max() > 0.05  # (the robot moved)
    (one, _, relaxed), (apart, _, relaxed_apart) = (
        _talos_reach(robot, False, c, 10, 0.3, unreachable=True) for c in (True, False))
    assert relaxed == relaxed_apart == 10 and np.abs(one - apart).max() < 1e-12


def _spy_bound_steps(monkeypatch) -> list[str]:
    """What each Stack.step_bound_compiled call did, from now on: "unbound" (no call), "taken"
    (the step taken in the kernel) or "finished" (the tick finished in Python)."""
    taken = []
    original = wbik.Stack.step_bound_compiled

    def spy(self, *args):
        out = original(self, *args)
        taken.append("unbound" if out is None else "taken" if out[0] is not None else
                     "finished")
        return out

    monkeypatch.setattr(wbik.Stack, "step_bound_compiled", spy)
    return taken


@needs_kernel
def test_a_contact_tick_and_its_step_in_one_kernel_call_is_solve_then_integrate(monkeypatch,
                                                                              robots):
    """solver.step on contacts and a support polygon whose rows the kernel writes: the tick
    and its integration in one call where the step needs no projection, else finished in
    Python (a step that ends a contact off its pose, a contact that cannot hold, the rows
    bound again when the left foot lifts): exactly solve then integrate, tick for tick."""
    monkeypatch.setenv("WBIK_KERNEL", "1")
    robot = robots("talos")
    taken = _spy_bound_steps(monkeypatch)
    for ticks, unreachable in ((60, False), (8, True)):
        (fused, _, relaxed), (apart, _, relaxed_apart) = (
            _talos_reach(robot, False, True, ticks, 0.3, unreachable, step)
            for step in (True, False))
        assert relaxed == relaxed_apart == (8 if unreachable else 0)
        assert np.array_equal(fused, apart)
    assert {"unbound", "taken", "finished"} <= set(taken)
    assert taken.count("taken") >= 20 and taken.count("finished") >= 10


def _panda_squeezed(robot, fused: bool, ticks: int = 160, record: bool = False):
    """The panda's hand starting between two balls (inside d_s: relaxed ticks) that move off
    aside (ticks 10-19: obstacles with a velocity), then driven into a wall while it turns
    (active rows, shortened steps), its gain lowered at tick 120. fused: solver.step, else
    solve then integrate; record:
    the scene's distances read after each step, as ``wbik.run`` does. Per tick: (q, dq and
    the reports)."""
    hand_frame = robot.frame_id("panda_hand")
    p0 = wbik.Configuration(robot).frame_pose(hand_frame).translation.copy()
    wall = wbik.Obstacle("wall", "box", pin.SE3(np.eye(3), np.array([0.5, 0.0, 0.45])),
                         size=[0.04, 0.6, 0.6])
    balls = [wbik.Obstacle(f"ball{i}", "sphere", pin.SE3(np.eye(3), p0 + [0, side * 0.09, 0]),
                           radius=0.05) for i, side in enumerate((1, -1))]
    scene = wbik.CollisionScene(robot, [wall, *balls])
    hand = wbik.FrameTask(robot, "panda_hand", 1.0, 0.5, gain=0.5)
    tasks = [hand, wbik.PostureTask(robot, 1e-4)]
    avoidance = wbik.CollisionAvoidance(scene, gain=2.0)
    stack = wbik.Stack(robot.nv, tasks, [wbik.ConfigurationLimit(robot),
                                         wbik.VelocityLimit(robot), avoidance])
    solver, conf = wbik.WeightedSolver(stack), wbik.Configuration(robot)
    assert stack._collisions is avoidance and solver._one_call is not None
    for t in tasks:
        t.set_target_from_configuration(conf)
    out = []
    for k in range(ticks):
        turn = pin.exp3(np.array([0.0, 0.0, 0.02])) @ hand.target.rotation
        hand.set_target(pin.SE3(turn, p0 + min(1.0, k / 100) * np.array([0.35, 0.1, -0.2])))
        for ball, side in zip(balls, (1, -1)):
            if 10 <= k < 20:
                ball.set_target(pin.SE3(np.eye(3), ball.target.translation + [0, side * 0.02, 0]))
            ball.feedforward = np.array([0, side * 2.0, 0, 0, 0, 0]) if 10 <= k < 20 else None
        if fused:
            dq = solver.step(conf, 0.01)
        else:
            dq = solver.solve(conf, 0.01)
            conf.integrate(dq)
        if k == 120:  # (a new gain between a tick and the reading of its rows)
            avoidance.gain = 1.5
        report = solver.report
        out.append((conf.q.copy(), dq, report.ok, report.status, report.step_fraction,
                    dict(report.relaxed), avoidance.active_rows(dq), avoidance.labels,
                    scene.last.d.copy()))
        if record:
            scene.distances(conf)
    return out


@needs_kernel
def test_a_collision_tick_and_its_step_in_one_kernel_call_is_solve_then_integrate(
        monkeypatch, robots):
    """solver.step on one collision avoidance: the kernel finds the pairs within range,
    writes their rows, solves, shortens the step as the step check says and takes it, in one
    call; a tick whose rows cannot all hold finishes in Python (elastic mode, from the
    kernel's rows), one with a moving obstacle is built in Python. Exactly solve then
    integrate, tick for tick: q, steps, step fractions, relaxed rows, active rows, pairs and
    distances; also with the distances read between ticks (the kernel reuses them)."""
    monkeypatch.setenv("WBIK_KERNEL", "1")
    robot = robots("panda")
    taken = _spy_bound_steps(monkeypatch)
    for record in (False, True):
        fused, apart = (_panda_squeezed(robot, step, record=record) for step in (True, False))
        for a, b in zip(fused, apart, strict=True):
            assert all(np.array_equal(x, y) for x, y in zip(a[:2] + a[-1:], b[:2] + b[-1:]))
            assert a[2:-1] == b[2:-1]
        assert all(a[2] for a in fused)  # (ok: relaxed, never failed)
        assert sum(bool(a[5]) for a in fused) >= 5 and sum(a[4] < 1 for a in fused) >= 10
        assert sum(a[6] > 0 for a in fused) >= 100
    assert taken.count("unbound") >= 20 and taken.count("finished") >= 10
    assert taken.count("taken") >= 200


@needs_kernel
def test_deferred_collision_rows_change_no_step_and_no_report(monkeypatch, robots):
    """A collision tick that finds its pairs itself leaves out the rows that cannot bind
    its step (CollisionAvoidance.defer_rows; the step checked after the solve): on TALOS's
    hands driven through each other, the same q, step fractions, rows and distances tick
    for tick as with every row written, read between ticks or not; rows were deferred,
    some computed after a solve, some of their ticks solved again (daqp's step); every
    enabled pair recomputed with plain Pinocchio stays at least d_s - 1 mm apart, and the
    twin run without avoidance crosses."""
    monkeypatch.setenv("WBIK_KERNEL", "1")
    robot, TICKS, DT = robots("talos"), 150, 0.03  # (33 Hz: steps the step check shortens)
    # (a scene each: a pair's GJK warm start is the one its first distance in range ended with)
    every, _ = _talos_hands_through(robot, wbik.CollisionScene(robot), TICKS, defer=False,
                                    dt=DT, read=True)
    deferred, avoidance = _talos_hands_through(robot, wbik.CollisionScene(robot), TICKS,
                                               dt=DT, read=True)
    unread, unread_avoidance = _talos_hands_through(robot, wbik.CollisionScene(robot), TICKS,
                                                    dt=DT)
    scene = avoidance.scene
    for a, b, c in zip(every, deferred, unread, strict=True):
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[0], c[0])
        assert a[1] == b[1] == c[1] and a[2] == b[2] and np.array_equal(a[3], b[3])
    assert sum(a[1] < 1 for a in every) >= 5  # (steps shortened: the step check ran)
    damper = unread_avoidance._compiled
    # (some ticks solved again: rows computed after the solve that daqp's step needs)
    assert damper.resolved > damper.solved_again >= 5, (damper.resolved, damper.solved_again)
    assert avoidance._compiled.resolved >= 5
    qs = np.array([a[0] for a in deferred])
    d = self_distances(robot, qs[::3], scene.pair_names)
    assert d.min() >= scene.safety_distance - 1e-3, scene.pair_names[d.min(0).argmin()]
    free, _ = _talos_hands_through(robot, None, TICKS, dt=DT)
    assert self_distances(robot, [a[0] for a in free[::10]], scene.pair_names).min() < 0


@needs_kernel
def test_the_hierarchy_in_one_kernel_call_matches_its_python_levels(monkeypatch, robots):
    """Three levels under two hard contacts: one kernel call per tick, the same run and
    level reports as the levels solved in Python; a contact that cannot hold makes the call
    fail, and the Python levels relax it, as without the kernel call."""
    monkeypatch.setenv("WBIK_KERNEL", "1")
    robot = robots("talos")
    (one, solver, relaxed), (apart, solver_apart, _) = (_talos_reach(robot, True, c)
                                                        for c in (True, False))
    assert relaxed == 0 and np.abs(one - apart).max() < 1e-10
    assert np.abs(one[-1] - one[0]).max() > 0.05  # (the robot moved)
    for a, b in zip(solver.levels(), solver_apart.levels(), strict=True):
        assert a.status == b.status == "solved" and abs(a.residual - b.residual) < 1e-10
        assert a.slack < 1e-9 and b.slack < 1e-9
    (one, _, relaxed), (apart, _, relaxed_apart) = (
        _talos_reach(robot, True, c, 5, unreachable=True) for c in (True, False))
    assert relaxed == relaxed_apart == 5 and np.abs(one - apart).max() < 1e-10


CLOSED_FORMS = [("ur5", "tool0", None), ("kinova", "j2s6s200_end_effector", None),
                ("panda", "panda_hand", {"panda_joint7": 0.3})]


@needs_kernel
@pytest.mark.parametrize("name, frame, locked", CLOSED_FORMS)
def test_the_closed_forms_branches_and_ik_results_are_the_same_on_both_paths(
        monkeypatch, name, frame, locked):
    """The closed form's shifts into the limits and its sort (AnalyticBranches), and the q
    converged IK returns (IKFinish): exactly the Python path's, on wide-range joints (ur5's
    +-2 pi), continuous joints (kinova) and a locked joint (panda), with references and
    returned q anywhere (several turns off, outside the limits)."""
    robot = load(name)
    ik, finish = {}, {}
    for compiled in (True, False):
        ik[compiled] = on_path(monkeypatch, compiled,
                               lambda: wbik.analytic_ik(robot, frame, locked))  # noqa: B023
        solver = on_path(monkeypatch, compiled, lambda: wbik.IKSolver(  # noqa: B023
            robot, [wbik.FrameTask(robot, frame)]))
        assert (solver._compiled_finish is not None) == compiled
        finish[compiled] = solver._finish
    assert ik[True]._compiled is not None and ik[False]._compiled is None
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(11)
    count = shifted = 0
    for _ in range(200):
        q = random_configuration(robot, rng)
        if locked:
            q[model.idx_qs[model.getJointId("panda_joint7")]] = 0.3
        pin.framesForwardKinematics(model, data, q)
        T = data.oMf[model.getFrameId(frame)]
        ref = random_configuration(robot, rng)
        ours, reference = ik[True].solve(T, ref).solutions, ik[False].solve(T, ref).solutions
        assert ours.shape == reference.shape and np.array_equal(ours, reference)
        count += len(ours)
        far = q.copy()
        far[robot.limited_q] += rng.uniform(-9.0, 9.0, len(robot.limited_q))
        assert np.array_equal(finish[True](far), finish[False](far))
        shifted += int(np.any(np.abs(finish[False](far) - far) > 1.0))
    assert count >= 200 and shifted >= 50


@needs_kernel
@pytest.mark.parametrize("name", ["talos", "panda"])
def test_collision_distances_and_rows_are_the_same_on_both_paths(monkeypatch, name):
    """The narrow phase (Coal's margin test, then its distance) and the distance rows:
    the same pairs, distances, witness points and normals exactly, the rows to 1e-12, and
    the step check's pair distances exactly, also when the kernel takes a distance from its
    last computation at the same placements and warm start (its memo); TALOS's own pairs,
    the panda against a ball, a box carried by its hand and the floor (a half-space,
    outside the broad phase)."""
    robot = load(name)
    obstacles = [] if name == "talos" else [
        wbik.Obstacle("ball", "sphere", pin.SE3(np.eye(3), np.array([0.4, 0.0, 0.5])),
                      radius=0.15),
        wbik.Obstacle("tool", "box", pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1])),
                      size=[0.05, 0.05, 0.1], frame="panda_hand"),
        wbik.Obstacle("floor", "plane", pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.05])))]
    scenes = {compiled: on_path(monkeypatch, compiled, lambda: wbik.CollisionScene(  # noqa: B023
        robot, obstacles, self_collision=name == "talos", influence_distance=0.08))
        for compiled in (True, False)}
    assert scenes[True]._compiled is not None and scenes[False]._compiled is None
    conf, rng, found = wbik.Configuration(robot), np.random.default_rng(4), 0
    for _ in range(25):
        conf.update(random_configuration(robot, rng))
        ours, reference = scenes[True].distances(conf), scenes[False].distances(conf)
        for key in ("pair", "d", "p_a", "p_b", "n", "approach"):
            assert np.array_equal(getattr(ours, key), getattr(reference, key)), key
        scale = max(1.0, np.max(np.abs(reference.rows), initial=0.0))
        assert ours.rows.shape == reference.rows.shape
        assert np.max(np.abs(ours.rows - reference.rows), initial=0.0) <= 1e-12 * scale
        some = list(range(0, len(scenes[True].pairs), 7))
        for _ in range(2):  # (the second time, at the same placements, from the kernel's memo)
            assert np.array_equal(scenes[True].pair_distances(conf, some),
                                  scenes[False].pair_distances(conf, some))
        found += len(ours)
    assert found >= 50
    assert scenes[True]._compiled.reused >= 25 * len(some)


def _talos_hands_through(robot, scene, ticks: int = 60, defer: bool = True,
                         dt: float = 0.01, read: bool = False, after_tick=None):
    """TALOS driving its hands through each other, feet held, as a robot script ticks
    (solver.step, ticks of dt s), under self-collision avoidance with this scene (None:
    none; defer: its rows deferred; read: its rows and distances read after each tick;
    after_tick(solver) called after each). Per tick: (q, step fraction[, rows' pairs, their
    distances]); the avoidance."""
    hands = [wbik.FrameTask(robot, f, 10.0, 0.0) for f in
             ("gripper_left_base_link", "gripper_right_base_link")]
    feet = [wbik.FrameTask(robot, f, 100.0, 100.0) for f in ("left_sole_link", "right_sole_link")]
    tasks = [*hands, *feet, wbik.ComTask(robot, 1.0), wbik.PostureTask(robot, 1e-3)]
    constraints = [wbik.ConfigurationLimit(robot), wbik.VelocityLimit(robot)]
    avoidance = None
    if scene is not None:
        avoidance = wbik.CollisionAvoidance(scene)
        avoidance.defer_rows = defer
        constraints.append(avoidance)
    solver = wbik.WeightedSolver(wbik.Stack(robot.nv, tasks, constraints))
    conf = wbik.Configuration(robot)
    for t in tasks:
        t.set_target_from_configuration(conf)
    starts = [h.target.translation.copy() for h in hands]
    out = []
    for k in range(ticks):  # each hand 0.4 m across, to the other side
        s = min(1.0, k / 40)
        for h, p0, side in zip(hands, starts, (-1.0, 1.0)):
            h.set_target(pin.SE3(h.target.rotation, p0 + [0.15 * s, side * 0.4 * s, 0.1 * s]))
        solver.step(conf, dt)
        assert solver.report.ok
        if after_tick is not None:
            after_tick(solver)
        rows = (avoidance.labels, scene.last.d.copy()) if read else ()
        out.append((conf.q.copy(), solver.report.step_fraction, *rows))
    return out, avoidance


@needs_kernel
def test_the_active_set_guess_is_not_mended_after_a_tick_where_it_gave_up(monkeypatch, robots):
    """On TALOS's hands driven through each other the collision tick's active-set guess
    gives up on some ticks (daqp takes them); the tick after each tries the last active set
    alone, one attempt per solve, while other ticks mend their guess."""
    monkeypatch.setenv("WBIK_KERNEL", "1")
    robot = robots("talos")
    seen = []  # per tick: (attempts so far, gave up at its end, ticks solved again so far)

    def watch(solver):
        kernel, damper = solver.stack._kernel, solver.stack._collisions._compiled
        seen.append((kernel.guess_attempts, kernel.guess_gave_up, damper.solved_again))

    _talos_hands_through(robot, wbik.CollisionScene(robot), 150, after_tick=watch)
    after_giving_up = mended = 0
    for (a0, gave_up, s0), (a1, _, s1) in zip(seen, seen[1:]):
        if gave_up:
            after_giving_up += 1
            assert a1 - a0 <= 1 + (s1 - s0)  # (one solve, and one per solve again)
        else:
            mended += a1 - a0 > 2
    assert after_giving_up >= 3 and mended >= 3, (after_giving_up, mended)


@needs_kernel
def test_coal_queries_on_two_threads_give_the_same_run(monkeypatch, robots):
    """The kernel's Coal queries spread over a worker thread: TALOS's hands driven through
    each other give the very trajectory of the calling thread alone, and the worker took
    part."""
    robot = robots("talos")
    monkeypatch.setenv("WBIK_KERNEL", "1")
    one, two = (wbik.CollisionScene(robot, threads=n) for n in (1, 2))
    alone, shared = (_talos_hands_through(robot, scene)[0] for scene in (one, two))
    assert one._compiled.threads == 1 and two._compiled.threads == 2
    assert one._compiled.worker_queries == 0 < two._compiled.worker_queries
    assert all(np.array_equal(a[0], b[0]) for a, b in zip(alone, shared, strict=True))
    with pytest.raises(wbik.WbikError, match="threads must be an integer >= 1"):
        wbik.CollisionScene(robot, threads=0)


def _scene_at(scene, q, pairs) -> tuple:
    """The pairs within range at q (pair, d, rows) and the given pairs' distances."""
    conf = wbik.Configuration(scene.robot, q)
    D = scene.distances(conf)
    return D.pair, D.d, D.rows, scene.pair_distances(conf, pairs)


@needs_kernel
def test_a_forked_process_runs_the_coal_queries_alone(monkeypatch, robots):
    """A process forked from one whose kernel has a worker thread (which a fork does not
    copy), asleep at the fork, finds the same pairs, distances and rows on its calling
    thread, and drops the kernel's narrow phase and ends without waiting for that worker."""
    import multiprocessing
    import time

    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("no fork on this platform")
    robot = robots("talos")
    monkeypatch.setenv("WBIK_KERNEL", "1")
    scene = wbik.CollisionScene(robot, threads=2)
    rng = np.random.default_rng(3)
    for _ in range(50):  # passes until the worker, started with the scene, has taken part
        q = random_configuration(robot, rng)
        scene.distances(wbik.Configuration(robot, q))
        if scene._compiled.worker_queries > 0:
            break
    assert scene._compiled.worker_queries > 0
    q[7:] += 0.01
    pairs = list(range(0, len(scene.pairs), 5))
    context = multiprocessing.get_context("fork")
    queue = context.Queue()

    def in_child() -> None:
        queue.put(_scene_at(scene, q, pairs))
        scene._compiled = None  # (its last reference: the narrow phase and its pool go)

    time.sleep(0.05)  # (the worker, idle, goes to sleep)
    child = context.Process(target=in_child)
    child.start()
    theirs = queue.get(timeout=60)
    child.join(timeout=60)
    if child.exitcode is None:
        child.kill()
    assert child.exitcode == 0
    ours = _scene_at(scene, q, pairs)
    assert len(ours[0]) > 10
    for a, b in zip(ours, theirs):
        assert np.array_equal(a, b)
    narrow, conf = scene._compiled, wbik.Configuration(robot, q)
    with pytest.raises(ValueError, match="a pair given twice"):
        narrow(conf.data, [4, 2, 4], 0.05)
    with pytest.raises(ValueError, match="a pair given twice"):
        narrow.limit_step(q, np.zeros(robot.nv), np.array([3, 3]), np.array([0.01, 0.01]),
                          0.02, 0.009, 0.05)


@needs_kernel
def test_the_collision_rows_bounds_are_the_same_on_both_paths():
    """The damper's lower bounds: the kernel's equal the Python formula's bit for bit, over
    distances above the aim, between it and d_s and deeper, with obstacles closing and
    opening pairs; and they mean what the damper says."""
    from wbik.constraints.collision import damper_lower

    rng = np.random.default_rng(5)
    d = np.concatenate([rng.uniform(-0.03, 0.06, 400), [0.012, 0.0098, 0.01, -0.0]])
    approach = rng.uniform(-0.5, 0.5, len(d))
    aim = np.full(len(d), 0.012)
    aim[::3] = 0.011  # (a pair that starts nearer: its own aim)
    args = (0.01, 1.3, aim, 0.05)  # dt, gain, aims, d_i
    ours = kernel.compiled.damper_lower(d, approach, *args)
    assert np.array_equal(ours, damper_lower(d, approach, *args))
    dt, gain, aim, di = args
    still = dt * approach
    assert np.all(ours[d > aim] < still[d > aim])  # may close, down to the aim
    assert np.array_equal(ours[d == aim], still[d == aim])
    below = d < aim
    assert np.any(below & (d > 0.01)) and np.all(ours[below] > still[below])  # must open
    assert np.isclose(damper_lower(np.array([di]), np.zeros(1), dt, gain, np.array([0.012]),
                                   di)[0], -dt * gain)


@needs_kernel
def test_the_kernels_broad_phase_must_be_on_the_scenes_geometry():
    robot = load("panda")
    ball = wbik.Obstacle("ball", "sphere", pin.SE3(np.eye(3), np.array([0.4, 0.0, 0.5])),
                         radius=0.1)
    one, other = (wbik.CollisionScene(robot, [ball]) for _ in range(2))
    with pytest.raises(ValueError, match="another geometry"):
        kernel.compiled.CollisionNarrow(one.model, one.geometry, one.geometry_data,
                                        one._joint_a.tolist(), one._joint_b.tolist(),
                                        broad=other._broad)


@needs_kernel
def test_the_collision_step_check_is_the_same_on_both_paths(monkeypatch):
    """CollisionAvoidance.limit_step (the step shortened so that no near pair ends inside
    its floor): the kernel's one call gives the Python path's fraction exactly, over TALOS
    configurations with pairs near or inside d_s and random steps: full steps, shortened
    ones and refused ones (0) among them, and steps long enough to check pairs that were not
    near."""
    robot = load("talos")
    avoid = {compiled: on_path(monkeypatch, compiled, lambda: wbik.CollisionAvoidance(
        wbik.CollisionScene(robot, influence_distance=0.08)))  # noqa: B023
        for compiled in (True, False)}
    assert avoid[True].scene._compiled is not None and avoid[False].scene._compiled is None
    conf, rng, seen, at_risk = wbik.Configuration(robot), np.random.default_rng(11), [], 0
    while len(seen) < 60:
        conf.update(random_configuration(robot, rng))
        for scale in (0.002, 0.02, 0.2):
            dq = scale * rng.uniform(-1, 1, robot.nv)
            fraction = avoid[True].limit_step(conf, dq)
            assert fraction == avoid[False].limit_step(conf, dq)
            seen.append(fraction)
            at_risk += avoid[True].scene._compiled.at_risk  # (pairs beyond the near ones)
    seen = np.array(seen)
    assert np.any(seen == 1.0) and np.any(seen == 0.0) and np.any((seen > 0) & (seen < 1))
    assert at_risk > 0


@needs_kernel
@pytest.mark.parametrize("name, exact", [("talos", False), ("panda", False), ("panda", True)])
def test_pairs_left_out_by_coherence_are_the_ones_out_of_range(monkeypatch, name, exact):
    """Along a smooth path (small steps, as ticks are), the kernel leaves out candidates
    whose last distance, less how far their geometries moved since, is still out of range,
    and takes Coal's margin test alone for those out of range when last seen: it must find
    exactly the Python path's pairs, distances and witness points at every step (the Python
    path tests every candidate with Coal), and leave some out; on hulls and on the exact
    meshes."""
    robot = load(name)
    model, conf, rng = robot.model, wbik.Configuration(robot), np.random.default_rng(7)
    q_from = random_configuration(robot, rng)
    conf.update(q_from)
    hand = "panda_hand" if name == "panda" else "gripper_left_base_link"
    above_hand = conf.frame_pose(robot.frame_id(hand)).translation + [0, 0, 0.2]
    obstacles = [] if name == "talos" else [
        wbik.Obstacle("ball", "sphere", pin.SE3(np.eye(3), above_hand), radius=0.1),
        wbik.Obstacle("floor", "plane", pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.02])))]
    scenes = {compiled: on_path(monkeypatch, compiled, lambda: wbik.CollisionScene(  # noqa: B023
        robot, obstacles, self_collision=name == "talos", influence_distance=0.08,
        exact_meshes=exact)) for compiled in (True, False)}
    skipped = found = tested = 0
    for _ in range(3):
        q_to = pin.integrate(model, q_from, 0.6 * rng.uniform(-1, 1, model.nv))
        for s in np.linspace(0.0, 1.0, 40):
            conf.update(pin.interpolate(model, q_from, q_to, s))
            ours, reference = scenes[True].distances(conf), scenes[False].distances(conf)
            for key in ("pair", "d", "p_a", "p_b", "n"):
                assert np.array_equal(getattr(ours, key), getattr(reference, key)), key
            skipped += scenes[True]._compiled.skipped
            tested += scenes[True]._compiled.tested
            found += len(ours)
        q_from = q_to
    assert found >= 30 and skipped >= 100 and tested >= 10, (found, skipped, tested)


def test_switched_off_the_python_path_runs_and_says_so(monkeypatch, robots):
    robot = robots("panda")
    monkeypatch.setenv("WBIK_KERNEL", "0")
    assert not kernel.active()
    assert kernel.status().startswith("Python path")
    assert wbik.Stack(robot.nv, [wbik.FrameTask(robot, "panda_hand")])._kernel is None


def test_a_kernel_built_against_another_pin_is_not_used(monkeypatch):
    """A pin upgraded after the build: the kernel is refused with the reason (not loaded,
    since Pinocchio's C++ types may have changed)."""
    if kernel._KERNEL is None:
        pytest.skip(f"kernel {kernel._MISSING}")
    monkeypatch.setattr(pin, "__version__", "0.0.1")
    module, why = kernel._load()
    assert module is None and "built against pin" in why and "0.0.1" in why


@pytest.mark.parametrize("switch", ["1", "0"])
def test_wbik_version_says_which_path_runs(switch):
    env = {**os.environ, "WBIK_KERNEL": switch}
    res = subprocess.run([sys.executable, "-m", "wbik", "--version"], capture_output=True,
                         text=True, env=env, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("wbik 0.1.0 (")
    if switch == "0":
        assert "Python path: compiled kernel switched off (WBIK_KERNEL=0)" in res.stdout
    elif kernel._KERNEL is not None:
        assert f"(compiled kernel, pin {pin.__version__}, daqp 0.11.0)" in res.stdout
    else:
        assert "Python path" in res.stdout


def test_a_missing_kernel_says_how_to_get_it(monkeypatch):
    """Installed without a C++ compiler: the reason and the remedy, and the Python path."""
    monkeypatch.setattr(kernel.importlib.util, "find_spec", lambda name: None)
    module, why = kernel._load()
    assert module is None and "without a C++ compiler" in why and "g++" in why
