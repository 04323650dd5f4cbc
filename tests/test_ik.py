"""Converged IK: reaches poses to tolerance inside the limits, floating bases, locked joints,
restarts, and clear errors for bad targets."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbik


def fk_targets(robot, frame, n, seed=0):
    rng = np.random.default_rng(seed)
    conf = wbik.Configuration(robot)
    fid = robot.frame_id(frame)
    out = []
    for _ in range(n):
        conf.update(robot.random_configuration(rng))
        out.append(conf.frame_pose(fid).copy())
    return out


@pytest.mark.parametrize("name, frame", [("panda", "panda_hand"), ("ur5", "tool0"),
                                         ("kinova", "j2s6s200_end_effector")])
def test_random_reachable_poses_converge_inside_limits(robots, name, frame):
    robot = robots(name) if name != "kinova" else wbik.load_robot("kinova")
    task = wbik.FrameTask(robot, frame)
    solver = wbik.IKSolver(robot, [task], time_budget=0.05)  # generous: CI machines are slow
    conf = wbik.Configuration(robot)
    for T in fk_targets(robot, frame, 40):
        task.set_target(T)
        result = solver.solve()
        assert result.converged, result.residuals
        conf.update(result.q)
        assert np.linalg.norm(conf.frame_pose(task.frame_id).translation - T.translation) < 1e-6
        R = conf.frame_pose(task.frame_id).rotation
        assert np.linalg.norm(pin.log3(T.rotation.T @ R)) < 1e-5
        assert robot.limit_violation(result.q) == 0.0
        if robot.model.nq != robot.nv:  # continuous joints stay on their unit circle
            assert np.allclose(np.linalg.norm(result.q.reshape(-1)[[0, 1]]), 1.0)



@pytest.mark.parametrize("name, frame", [("panda", "panda_hand"),
                                         ("kinova", "j2s6s200_end_effector")])
def test_iterations_on_random_poses_stay_few(robots, name, frame):
    """The damping schedule, line search and restart rule, counted in iterations (not time,
    so deterministic): 300 random poses from the start posture. Measured: median 9-10, mean
    13.7-13.8; the schedule before the half-step line search, residual damping and near-goal
    patience needed a mean of 16.4 (panda) and 19.0 (kinova)."""
    robot = robots(name) if name != "kinova" else wbik.load_robot("kinova")
    task = wbik.FrameTask(robot, frame)
    solver = wbik.IKSolver(robot, [task], time_budget=10.0, max_restarts=100)
    iterations = []
    for T in fk_targets(robot, frame, 300, seed=3):
        task.set_target(T)
        result = solver.solve()
        assert result.converged, result.residuals
        iterations.append(result.iterations)
    assert np.median(iterations) <= 11
    assert np.mean(iterations) <= 15.5


def test_solve_ik_accepts_frames_to_poses_and_positions(robots):
    robot = robots("panda")
    T = fk_targets(robot, "panda_hand", 1, seed=3)[0]
    quat = pin.Quaternion(T.rotation)
    result = wbik.solve_ik(robot, {"panda_hand": (T.translation, [quat.w, quat.x, quat.y, quat.z])})
    assert result.converged and result.status == "converged"
    result = wbik.solve_ik(robot, {"panda_hand": T.translation})  # position only
    assert result.converged and result.residuals["panda_hand"]["error"] < 1e-6
    assert set(result.joint_values(robot)) == set(robot.joint_names)


def test_talos_hand_to_a_pose_with_feet_fixed(robots):
    robot = robots("talos")
    conf = wbik.Configuration(robot)
    feet = [wbik.FrameTask(robot, f) for f in ("left_foot", "right_foot")]
    for f in feet:
        f.set_target_from_configuration(conf)
    hand = wbik.FrameTask(robot, "left_hand")
    hand.set_target_from_configuration(conf)
    hand.target.translation += [0.15, 0.1, 0.2]
    result = wbik.solve_ik(robot, [*feet, hand], time_budget=0.1)
    assert result.converged, result.residuals
    for f in feet:
        assert result.residuals[f.name]["position_error"] < 1e-6
    assert abs(np.linalg.norm(result.q[3:7]) - 1) < 1e-12
    assert robot.limit_violation(result.q) == 0.0


def test_locked_joints_solve_on_the_sub_chain():
    arm = wbik.load_robot("talos", locked_joints=["leg_*", "torso_*", "arm_right_*", "head_*",
                                                  "gripper_*", "root_joint"])
    assert arm.joint_names == [f"arm_left_{i}_joint" for i in range(1, 8)] and arm.nv == 7
    T = fk_targets(arm, "gripper_left_base_link", 1, seed=5)[0]
    result = wbik.solve_ik(arm, {"gripper_left_base_link": T}, time_budget=0.05)
    assert result.converged


def test_unreachable_target_reports_its_residual_without_raising(robots):
    robot = robots("ur5")
    result = wbik.solve_ik(robot, {"tool0": np.array([3.0, 0.0, 0.5])}, time_budget=0.01)
    assert not result.converged and result.status == "not converged"
    assert 1.5 < result.residuals["tool0"]["error"] < 3.0  # the arm reaches ~1 m
    assert result.restarts > 0 and result.time >= 0.01
    assert robot.limit_violation(result.q) == 0.0 and np.all(np.isfinite(result.q))


@pytest.mark.parametrize("target, message", [
    ({"tool0": [np.nan, 0, 0]}, "finite"),
    ({"tool0": ([0.3, 0, 0.3], [0, 0, 0, 0])}, "quaternion"),
    ({"tool1": [0.3, 0, 0.3]}, "tool0"),
    ({"tool0": np.full((4, 4), np.nan)}, "pose"),
    ([], "Task"),
])
def test_bad_targets_are_clear_errors(robots, target, message):
    with pytest.raises(wbik.WbikError, match=message):
        wbik.solve_ik(robots("ur5"), target)


def test_targets_sharing_a_name_are_an_error(robots):
    # their residuals are reported by name: one would hide the other
    robot = robots("ur5")
    tasks = [wbik.PositionTask(robot, "tool0"), wbik.OrientationTask(robot, "tool0")]
    with pytest.raises(wbik.WbikError, match="unique; repeated: tool0"):
        wbik.solve_ik(robot, tasks)
    tasks[1].name = "tool0 orientation"
    conf = wbik.Configuration(robot, robot.random_configuration(np.random.default_rng(1)))
    for task in tasks:
        task.set_target_from_configuration(conf)
    result = wbik.solve_ik(robot, tasks)
    assert result.converged and set(result.residuals) == {"tool0", "tool0 orientation"}


def test_ik_over_other_tasks_alignment_and_posture_free(robots):
    robot = robots("panda")
    align = wbik.AlignmentTask(robot, "panda_hand", vector=[0, 0, 1], reference=[0, 0, -1])
    pos = wbik.PositionTask(robot, "panda_hand")
    pos.set_target([0.5, 0.1, 0.3])
    result = wbik.solve_ik(robot, [align, pos], tolerance=1e-8, time_budget=0.05)
    assert result.converged
    assert abs(result.residuals[align.name]["error"]) < 1e-8


def test_weighted_targets_converge_to_the_same_tolerances(robots):
    """Weights scale the cost, not the tolerances: a heavy target still stops on time."""
    robot = robots("panda")
    T = fk_targets(robot, "panda_hand", 1, seed=9)[0]
    task = wbik.FrameTask(robot, "panda_hand", position_weight=100.0, orientation_weight=0.01)
    task.set_target(T)
    result = wbik.solve_ik(robot, [task], time_budget=0.05)
    assert result.converged
    assert result.residuals["panda_hand"]["position_error"] < 1e-6
    assert result.residuals["panda_hand"]["orientation_error"] < 1e-5
