"""Robots at the edges: no degree of freedom left, a locked floating base, frames sharing a
name, an SDF model, tasks and configurations of different robots, full-turn joints in IK and
a one-off IK on a busy (or cold) process."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

import wbik
from wbik.robot import Robot

JOINTLESS = """<robot name="brick">
  <link name="base"/><link name="tip"/>
  <joint name="fix" type="fixed"><parent link="base"/><child link="tip"/>
    <origin xyz="0 0 1"/></joint>
</robot>
"""


def wbik_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "wbik", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


# ---- no degree of freedom ---------------------------------------------------------------------
def test_a_robot_without_a_degree_of_freedom_is_a_clear_error(tmp_path):
    urdf = tmp_path / "brick.urdf"
    urdf.write_text(JOINTLESS)
    with pytest.raises(wbik.WbikError, match="no movable joint"):
        wbik.load_robot(str(urdf))
    with pytest.raises(wbik.WbikError, match="lock every joint"):
        wbik.load_robot("ur5", locked_joints=["*"])
    with pytest.raises(wbik.WbikError, match="lock every joint"):  # a free flyer alone
        wbik.load_robot("hector", locked_joints=["root_joint"])
    model = pin.buildModelFromUrdf(str(urdf))  # the API too: nothing to move, no crash later
    with pytest.raises(wbik.WbikError, match="no degree of freedom"):
        Robot("brick", model, None, None, {"neutral": pin.neutral(model)}, "neutral")


def test_the_cli_refuses_a_robot_without_a_degree_of_freedom(tmp_path):
    """These crashed the process (a segmentation fault in Pinocchio), and `check` said ok."""
    urdf = tmp_path / "brick.urdf"
    urdf.write_text(JOINTLESS)
    locked = tmp_path / "locked.yaml"
    locked.write_text("robot:\n  name: ur5\n  locked_joints: ['*']\nduration: 0.1\ntasks:\n"
                      "  - {type: frame, frame: tool0}\n")
    jointless = tmp_path / "jointless.yaml"
    jointless.write_text(f"robot: {urdf}\nduration: 0.1\ntasks:\n  - {{type: frame, "
                         "frame: tip}\n")
    for args, says in [(("check", str(locked)), "lock every joint"),
                       (("run", str(locked)), "lock every joint"),
                       (("check", str(jointless)), "no movable joint"),
                       (("run", str(jointless)), "no movable joint"),
                       (("ik", str(urdf), "--frame", "tip", "--position", "0", "0", "1"),
                        "no movable joint"),
                       (("ik", "ur5", "--frame", "tool0", "--position", "0", "0", "1",
                         "--locked-joint", "*"), "lock every joint")]:
        res = wbik_cli(*args)
        assert res.returncode == 2, (args, res.returncode, res.stderr)
        assert says in res.stderr and "Traceback" not in res.stderr
        if args[0] in ("check", "run"):  # the file, line and key
            assert f"{args[1]}:" in res.stderr and "robot" in res.stderr


# ---- a locked floating base ---------------------------------------------------------------------
def test_locking_the_root_joint_fixes_the_base_and_keeps_every_velocity_limit(robots):
    full = robots("talos")
    fixed = wbik.load_robot("talos", locked_joints=["root_joint"])
    assert full.floating_base and not fixed.floating_base
    assert fixed.base_v == slice(0, 0) and fixed.nv == full.nv - 6
    for j in range(1, fixed.model.njoints):  # each joint keeps its own limit
        name = fixed.model.names[j]
        jf = full.model.getJointId(name)
        assert fixed.velocity_limit[fixed.model.idx_vs[j]] == \
            full.velocity_limit[full.model.idx_vs[jf]], name
    assert np.all(np.isfinite(fixed.velocity_limit))
    # the base stays where the default posture puts it; the posture task covers every joint
    conf = wbik.Configuration(fixed)
    sole = fixed.frame_id("left_sole_link")
    assert np.allclose(conf.frame_pose(sole).translation,
                       wbik.Configuration(full).frame_pose(full.frame_id("left_sole_link"))
                       .translation)
    assert len(wbik.PostureTask(fixed).selection) == fixed.nv
    # a far target: every step within the velocity limits (this reached 267 rad/s on a
    # 7 rad/s joint while the first six joints were taken for the base)
    hand = wbik.FrameTask(fixed, "gripper_left_base_link")
    hand.set_target_from_configuration(conf)
    hand.target.translation += [0.4, -0.3, 0.4]
    stack = wbik.Stack(fixed.nv, [hand, wbik.PostureTask(fixed, weight=1e-6)],
                       [wbik.ConfigurationLimit(fixed), wbik.VelocityLimit(fixed)])
    solver, dt = wbik.WeightedSolver(stack), 0.005
    for _ in range(40):
        dq = solver.solve(conf, dt)
        assert np.all(np.abs(dq) <= fixed.velocity_limit * dt * (1 + 1e-9))
        conf.integrate(dq)
        assert fixed.limit_violation(conf.q) == 0.0


def test_floating_base_needs_a_free_flyer_root(robots):
    ur5 = robots("ur5")
    with pytest.raises(wbik.WbikError, match="free-flyer root"):
        Robot("ur5", ur5.model, None, None, dict(ur5.postures), ur5.default_posture,
              floating_base=True)


# ---- frames that share a name, an SDF model ---------------------------------------------------
def test_a_name_shared_by_a_joint_and_a_body_frame_means_the_body_frame():
    z1 = wbik.load_robot("z1")  # its gripper link is named like the fixed joint before it
    assert z1.shared_frame_names == {"gripperStator": ["body", "fixed joint"]}
    fid = z1.frame_id("gripperStator")
    assert z1.model.frames[fid].type == pin.FrameType.BODY
    assert z1.model.frames[fid].name == "gripperStator"
    task = wbik.FrameTask(z1, "gripperStator")
    conf = wbik.Configuration(z1, z1.random_configuration(np.random.default_rng(2)))
    task.set_target_from_configuration(conf)
    assert wbik.solve_ik(z1, [task], time_budget=0.05).converged
    res = wbik_cli("frames", "z1")
    assert res.returncode == 0, res.stderr
    line = next(s for s in res.stdout.splitlines() if s.strip().startswith("gripperStator"))
    assert "body and fixed joint frames share this name: it means the body frame" in line
    assert res.stdout.count("\n  gripperStator") == 1  # listed once
    res = wbik_cli("ik", "z1", "--frame", "gripperStator", "--position", "0.3", "0.1", "0.3")
    assert res.returncode == 0, res.stderr
    assert "Several frames" not in res.stderr


def test_an_sdf_robot_says_why_it_cannot_load():
    """example-robot-data's own message asks for "pinocchio >= 3.0.0" whatever the version."""
    if getattr(pin, "WITH_SDFORMAT", False):
        pytest.skip("this Pinocchio reads SDF: cassie fails on its closed loops instead")
    with pytest.raises(wbik.WbikError, match="SDF model .* without SDF support") as info:
        wbik.load_robot("cassie")
    assert "3.0.0" not in str(info.value)
    res = wbik_cli("frames", "cassie")
    assert res.returncode == 2 and "SDF" in res.stderr and "Traceback" not in res.stderr


# ---- tasks and configurations of different robots --------------------------------------------
def test_a_task_of_another_robot_is_an_error_not_a_wrong_frame(robots):
    panda, ur5 = robots("panda"), robots("ur5")
    hand = wbik.FrameTask(panda, "panda_hand")
    conf = wbik.Configuration(ur5)
    other = r"'panda_hand' was built on (robot 'panda'|another robot than 'ur5')"
    with pytest.raises(wbik.WbikError, match=other):
        wbik.WeightedSolver(wbik.Stack(ur5.nv, [hand])).solve(conf, 0.01)
    with pytest.raises(wbik.WbikError, match="nv = 7, robot 'ur5' has nv = 6"):
        wbik.WeightedSolver(wbik.Stack(panda.nv, [hand])).solve(conf, 0.01)
    with pytest.raises(wbik.WbikError, match=other):
        wbik.solve_ik(ur5, [hand])
    with pytest.raises(wbik.WbikError, match="built on robot 'panda'"):
        wbik.solve_ik(ur5, {"tool0": [0.3, 0.0, 0.3]}, contacts=[wbik.Contact(panda, "panda_hand")])
    with pytest.raises(wbik.WbikError, match="nv = 6"):  # a posture task of a larger robot
        wbik.Stack(ur5.nv, [wbik.PostureTask(panda)])
    xarm = wbik.load_robot("xarm7")  # nv 7 too: the posture task is still another robot's
    with pytest.raises(wbik.WbikError, match="'posture' was built on (robot 'panda'|another)"):
        wbik.Stack(xarm.nv, [wbik.PostureTask(panda)]).build(wbik.Configuration(xarm), 0.01)
    # the same frame on a robot with the same frames is the same frame: tool0 of a UR10 on
    # the UR5 (the shoulder-to-tool frames are numbered alike), and a robot loaded twice
    wbik.Stack(ur5.nv, [wbik.FrameTask(wbik.load_robot("ur10"), "tool0")]).build(conf, 0.01)
    twin = wbik.load_robot("panda")
    task = wbik.FrameTask(twin, "panda_hand")
    task.set_target_from_configuration(wbik.Configuration(twin))
    assert wbik.solve_ik(panda, [task]).converged
    wbik.WeightedSolver(wbik.Stack(panda.nv, [task])).solve(wbik.Configuration(panda), 0.01)


# ---- full-turn joints ---------------------------------------------------------------------------
@pytest.mark.parametrize("analytic", [True, False])
def test_full_turn_joints_come_back_nearest_the_start(robots, analytic):
    """UR5 joints span 4 pi: a joint at 0 was printed as -6.28 (wrapped into [lower, lower +
    2 pi)). Each comes back at its whole-turn representative nearest q_init (inside the
    limits)."""
    robot = robots("ur5")
    turn = (robot.upper - robot.lower) >= 2 * np.pi - 1e-9
    qi, lo, hi = robot.limited_q[turn], robot.lower[turn], robot.upper[turn]
    task = wbik.FrameTask(robot, "tool0")
    solver = wbik.IKSolver(robot, [task], time_budget=0.05, analytic=analytic)
    conf, rng = wbik.Configuration(robot), np.random.default_rng(4)
    for _ in range(30):
        conf.update(robot.random_configuration(rng))
        task.set_target_from_configuration(conf)
        q_init = robot.random_configuration(rng)
        result = solver.solve(q_init)
        assert result.converged
        d = np.abs(result.q[qi] - q_init[qi])
        for shift in (-2 * np.pi, 2 * np.pi):  # no other representative inside is nearer
            other = result.q[qi] + shift
            inside = (other >= lo) & (other <= hi)
            assert np.all(~inside | (d <= np.abs(other - q_init[qi]) + 1e-9))
    # the default posture's pan joint (0) and a target near it: a small angle, not -2 pi
    res = wbik_cli("ik", "ur5", "--frame", "tool0", "--position", "0.4", "0.2", "0.5",
                   "--quat-wxyz", "0", "1", "0", "0", "--json")
    assert res.returncode == 0, res.stderr
    assert abs(json.loads(res.stdout)["joints"]["shoulder_pan_joint"][0]) < np.pi


def test_a_one_turn_range_keeps_the_representative_inside_it():
    robot = wbik.load_robot("ur5_limited")  # every joint in [-pi, pi]
    q_init = np.array([3.0, -1.0, 1.5, -2.0, -1.5, 0.5])
    goal = q_init.copy()
    goal[0] = 3.3 - 2 * np.pi  # 3.3 is the nearest to 3.0 but past pi
    task = wbik.FrameTask(robot, "tool0")
    task.set_target_from_configuration(wbik.Configuration(robot, goal))
    # the iteration turns joint 0 from 3.0 to 3.3 (a full-turn joint has no bound in it)
    result = wbik.IKSolver(robot, [task], analytic=False, time_budget=0.05).solve(q_init)
    assert result.converged and robot.limit_violation(result.q) == 0.0
    assert abs(result.q[0] - goal[0]) < 1e-6, result.q
    # (the closed form ranks its branches by distance inside the limits: another may win)
    result = wbik.IKSolver(robot, [task], time_budget=0.05).solve(q_init)
    assert result.converged and robot.limit_violation(result.q) == 0.0


# ---- a one-off solve on a busy or cold process ---------------------------------------------------
def test_each_start_runs_a_minimum_of_iterations_before_the_clock_stops_it(robots):
    """A machine busy elsewhere (or a new process's first calls) can take the whole budget in
    one iteration: a start still gets min_iterations."""
    robot = robots("ur5")
    conf = wbik.Configuration(robot)
    task = wbik.FrameTask(robot, "tool0")
    task.set_target_from_configuration(conf)
    task.target.translation += [0.05, -0.03, 0.04]
    result = wbik.solve_ik(robot, [task], time_budget=1e-9, analytic=False)  # gone at once
    assert result.converged and result.path == "numerical"
    assert result.iterations > 1
    result = wbik.solve_ik(robot, [task], time_budget=1e-9, analytic=False, min_iterations=1)
    assert not result.converged and result.iterations == 1
    with pytest.raises(wbik.WbikError, match="min_iterations"):
        wbik.IKSolver(robot, [task], min_iterations=0)
    res = wbik_cli("ik", "ur5", "--frame", "tool0", "--position", "0.4", "0.2", "0.5",
                   "--time-budget", "0.000001")
    assert res.returncode == 0, res.stdout + res.stderr


def test_warm_up_is_untimed_and_draws_no_restart(robots):
    robot = robots("ur5")
    unreachable = {"tool0": np.array([3.0, 0.0, 0.5])}
    cold = wbik.IKSolver(robot, wbik.ik.make_targets(robot, unreachable), time_budget=10.0,
                         max_restarts=3, seed=5)
    warm = wbik.IKSolver(robot, wbik.ik.make_targets(robot, unreachable), time_budget=10.0,
                         max_restarts=3, seed=5)
    warm.warm_up()
    a, b = cold.solve(), warm.solve()
    assert not a.converged and a.restarts == b.restarts == 3
    assert np.array_equal(a.q, b.q) and a.iterations == b.iterations
    assert warm.time_budget == 10.0 and warm.max_restarts == 3
