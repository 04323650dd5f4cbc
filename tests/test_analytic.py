"""Closed-form IK (eaik's subproblem decomposition), checked with plain Pinocchio: every
returned solution reproduces the pose and lies inside the limits, the generating
configuration is among the solutions (none is missed), and the numerical solutions from many
starts are all among them."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

import wbik
from wbik.analytic import AnalyticIK, AnalyticSweep, analytic_ik, seeder

pytest.importorskip("eaik.pybindings.EAIK")

CASES = [("ur5", "tool0", None), ("ur10", "tool0", None),
         ("panda", "panda_hand", "panda_joint7")]


def pose_error(model, data, q, frame_id, T):
    pin.framesForwardKinematics(model, data, q)
    error = T.actInv(data.oMf[frame_id])
    return np.linalg.norm(error.translation), np.linalg.norm(pin.log3(error.rotation))


@pytest.mark.parametrize("name, frame, lock", CASES)
def test_every_solution_reproduces_the_pose_inside_the_limits(name, frame, lock):
    robot = wbik.load_robot(name)
    model, data = robot.model, robot.model.createData()
    fid = model.getFrameId(frame)
    rng = np.random.default_rng(7)
    solvers = {}
    found = 0
    for k in range(1000):
        q = robot.random_configuration(rng)
        locked = None
        if lock is not None:  # joint 7 locked at the target's own value
            value = np.trunc(10 * q[model.idx_qs[model.getJointId(lock)]]) / 10  # in range
            q[model.idx_qs[model.getJointId(lock)]] = value
            locked = {lock: value}
        key = None if locked is None else locked[lock]
        if key not in solvers:
            solvers[key] = analytic_ik(robot, frame, locked)
        pin.framesForwardKinematics(model, data, q)
        T = data.oMf[fid].copy()
        result = solvers[key].solve(T, robot.q0)
        assert len(result.solutions) and not result.polished
        for s in result.solutions:
            dp, dr = pose_error(model, data, s, fid, T)
            assert dp < 1e-9 and dr < 1e-9, (k, dp, dr)
            assert robot.limit_violation(s) == 0.0
        if k < 100:  # none missed: the configuration that made the target is a solution
            every = result.every()
            found += any(np.abs(s - q).max() < 1e-7 for s in every)
            for s in every[:: max(1, len(every) // 16)]:
                assert max(pose_error(model, data, s, fid, T)) < 1e-9
                assert robot.limit_violation(s) == 0.0
    assert found == 100


@pytest.mark.parametrize("name, frame, lock", CASES)
def test_numerical_solutions_from_50_starts_are_among_the_analytic_ones(name, frame, lock):
    robot = wbik.load_robot(name)
    model, data = robot.model, robot.model.createData()
    fid = model.getFrameId(frame)
    rng = np.random.default_rng(3)
    locks = [lock] if lock else []
    reduced = wbik.load_robot(name, locked_joints=robot_locked(name) + locks)
    for _ in range(3):
        q = robot.random_configuration(rng)
        if lock:  # the reduced model locks joint 7 at the default posture's value
            q[model.idx_qs[model.getJointId(lock)]] = robot.q0[model.idx_qs[
                model.getJointId(lock)]]
        pin.framesForwardKinematics(model, data, q)
        T = data.oMf[fid].copy()
        every = analytic_ik(reduced, frame).solve(T, reduced.q0).every()
        task = wbik.FrameTask(reduced, frame)
        task.set_target(T)
        numerical = wbik.IKSolver(reduced, [task], max_restarts=0, analytic=False,
                                  time_budget=1.0)
        converged = 0
        for _ in range(50):
            res = numerical.solve(reduced.random_configuration(rng))
            if res.converged:
                converged += 1
                # (a converged numerical q is within 1e-6 m of the pose: near a singularity
                # that is up to ~1e-4 rad in the joints; branches lie radians apart)
                assert min(np.abs(res.q - s).max() for s in every) < 1e-3
        assert converged >= 5


def robot_locked(name):
    return ["panda_finger_joint*"] if name == "panda" else []


def test_solve_ik_converges_on_the_closed_form_and_says_so():
    robot = wbik.load_robot("ur5")
    model, data = robot.model, robot.model.createData()
    q = robot.random_configuration(np.random.default_rng(1))
    pin.framesForwardKinematics(model, data, q)
    T = data.oMf[model.getFrameId("tool0")].copy()
    res = wbik.solve_ik(robot, {"tool0": T}, time_budget=0.5)
    assert res.converged and res.path == "analytic" and res.iterations == 1
    assert max(pose_error(model, data, res.q, model.getFrameId("tool0"), T)) < 1e-9
    off = wbik.solve_ik(robot, {"tool0": T}, analytic=False, time_budget=0.5)
    assert off.converged and off.path == "numerical"


def test_panda_sweeps_joint_7_and_falls_back_to_numerical():
    robot = wbik.load_robot("panda")
    assert isinstance(seeder(robot, "panda_hand"), AnalyticSweep)
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(5)
    paths = []
    for _ in range(30):
        q = robot.random_configuration(rng)
        pin.framesForwardKinematics(model, data, q)
        res = wbik.solve_ik(robot, {"panda_hand": data.oMf[model.getFrameId("panda_hand")]},
                            time_budget=0.5)  # (a loaded machine must not fail the test)
        assert res.converged
        paths.append(res.path)
    assert paths.count("analytic") >= 25


def test_a_chain_without_decomposition_says_why_and_solves_numerically():
    robot = wbik.load_robot("panda", locked_joints=["panda_finger_joint*", "panda_joint3"])
    with pytest.raises(wbik.WbikError, match="no known subproblem decomposition"):
        analytic_ik(robot, "panda_hand")
    assert seeder(robot, "panda_hand") is None
    model, data = robot.model, robot.model.createData()
    q = robot.random_configuration(np.random.default_rng(2))
    pin.framesForwardKinematics(model, data, q)
    res = wbik.solve_ik(robot, {"panda_hand": data.oMf[model.getFrameId("panda_hand")]},
                        time_budget=0.05)
    assert res.converged and res.path == "numerical"
    with pytest.raises(wbik.WbikError, match="7 free joints.*lock one"):
        analytic_ik(wbik.load_robot("panda"), "panda_hand")
    with pytest.raises(wbik.UnknownNameError, match="nonexistent"):
        analytic_ik(wbik.load_robot("panda"), "panda_hand", {"nonexistent": 0.0})
    with pytest.raises(wbik.WbikError, match="does not move"):
        analytic_ik(wbik.load_robot("talos"), "gripper_left_base_link", {"head_1_joint": 0.0})


def test_an_arm_on_a_mobile_base_with_the_base_fixed():
    robot = wbik.load_robot("ur5", mobile_base=True)
    model, data = robot.model, robot.model.createData()
    ref = robot.q0
    ref[:4] = [0.3, -0.2, np.cos(0.7), np.sin(0.7)]  # the base somewhere, turned
    ik = AnalyticIK(robot, "tool0", reference=ref)
    q = robot.random_configuration(np.random.default_rng(4), base=ref)
    pin.framesForwardKinematics(model, data, q)
    T = data.oMf[model.getFrameId("tool0")].copy()
    result = ik.solve(T, ref)
    assert any(np.abs(s - q).max() < 1e-7 for s in result.every())
    for s in result.solutions:
        assert np.array_equal(s[:4], ref[:4])  # the base stays
        assert max(pose_error(model, data, s, model.getFrameId("tool0"), T)) < 1e-9


def test_a_near_decomposable_chain_is_snapped_and_polished():
    robot = wbik.load_robot("ur5")
    model = robot.model
    # tilt one joint's axis by 3 micro-radians: the decomposition fails unless snapped
    j = model.getJointId("elbow_joint")
    model.jointPlacements[j] = model.jointPlacements[j] * pin.SE3(
        pin.exp3(np.array([3e-6, 0.0, 0.0])), np.zeros(3))
    try:
        ik = AnalyticIK(robot, "tool0")
        assert ik.snapped
        data = model.createData()
        q = robot.random_configuration(np.random.default_rng(6))
        pin.framesForwardKinematics(model, data, q)
        T = data.oMf[model.getFrameId("tool0")].copy()
        result = ik.solve(T, robot.q0)
        assert result.polished and len(result.solutions)
        for s in result.solutions:
            assert max(pose_error(model, data, s, model.getFrameId("tool0"), T)) < 1e-9
    finally:
        model.jointPlacements[j] = model.jointPlacements[j] * pin.SE3(
            pin.exp3(np.array([-3e-6, 0.0, 0.0])), np.zeros(3))


def wbik_cli(*args):
    return subprocess.run([sys.executable, "-m", "wbik", *args], capture_output=True,
                          text=True, timeout=120)


def test_cli_all_prints_every_solution():
    args = ["ik", "ur5", "--frame", "tool0", "--position", "0.4", "0.2", "0.3",
            "--quat-wxyz", "0", "1", "0", "0", "--all"]
    res = wbik_cli(*args)
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines()[0].startswith("256 solutions")
    res = wbik_cli(*args, "--json")
    out = json.loads(res.stdout)
    assert len(out["solutions"]) == 256 and out["family"] == "6R-THREE_INNER_PARALLEL"
    res = wbik_cli("ik", "ur5", "--frame", "tool0", "--position", "0.4", "0.2", "0.3", "--all")
    assert res.returncode == 2 and "--quat-wxyz" in res.stderr
    res = wbik_cli("ik", "ur5", "--frame", "tool0", "--position", "3", "0", "0",
                   "--quat-wxyz", "1", "0", "0", "0", "--all")
    assert res.returncode == 3 and res.stdout.startswith("0 solutions")


def test_the_sweep_spreads_its_tries_over_the_range():
    """After the value nearest the reference, each try is the value farthest from those
    tried: every value once, the far end of the range second."""
    from wbik.analytic import _spread_order

    values = np.linspace(-2.0, 2.0, 16)
    for first in (0, 5, 15):
        order = _spread_order(values, first)
        assert order[0] == first and sorted(order) == list(range(16))
        assert order[1] == (15 if values[first] < 0 else 0)
        taken = [first, order[1]]
        for k in order[2:5]:  # each the farthest from all taken before it
            gaps = np.min(np.abs(values[:, None] - values[taken][None, :]), axis=1)
            assert gaps[k] == gaps.max()
            taken.append(k)
    sweep = seeder(wbik.load_robot("panda"), "panda_hand")
    assert [o[0] for o in sweep._orders] == list(range(len(sweep.values)))
