"""Every robot of example-robot-data through ``wbik.load_robot``: converged IK on an end frame,
a short task stack within the limits, and self-collision avoidance checked pair by pair with
plain Pinocchio; the robots that cannot work fail with a clear WbikError that says why.

Each robot is loaded once (the registry's, which the other tests share, through the session
fixture); its meshes are most of the ~1 min this takes. The IK budget and the stack's ticks are
short: the point is that every model works, not how well.
"""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest
from example_robot_data.robots_loader import ROBOTS

import wbik
from conftest import run_under_limits, self_distances
from wbik.robot import registry_names

# robot -> what its error must say
CANNOT = {
    # an SDF model (with closed kinematic loops): this Pinocchio has no SDFormat
    "cassie": "SDF model",
}
if getattr(pin, "WITH_SDFORMAT", False):  # (then its loops are the reason)
    CANNOT["cassie"] = "closed kinematic loops"

DT, TICKS = 0.01, 15

NO_PAIRS = {  # robot -> why it has no self-collision scene (its error says so)
    "alexander": "no collision geometry", "asr_twodof": "no collision geometry",
    "human": "no collision geometry", "simple_humanoid_classical": "no collision geometry",
    "hector": "no collision pair to watch", "iris": "no collision pair to watch",
    "simple_humanoid": "no collision pair to watch",
}


def end_frame(robot: wbik.Robot) -> str:
    """The registry's end effector, else the frame furthest down the kinematic tree (the most
    joints from the root; a body frame, the last such, on ties)."""
    if "end_effector" in robot.frames:
        return robot.frames["end_effector"]
    m = robot.model
    best = max(range(m.nframes), key=lambda i: (len(m.supports[m.frames[i].parentJoint]),
                                                m.frames[i].type == pin.FrameType.BODY, i))
    return m.frames[best].name


def random_q(robot: wbik.Robot, rng: np.random.Generator) -> np.ndarray:
    """Inside the limits; a floating base moved up to 0.3 m and turned up to 0.5 rad."""
    q = robot.random_configuration(rng)
    if robot.floating_base:
        q[:3] += rng.uniform(-0.3, 0.3, 3)
        R = pin.Quaternion(q[3:7]).normalized().matrix() @ pin.exp3(rng.uniform(-0.3, 0.3, 3))
        q[3:7] = pin.Quaternion(R).coeffs()
    return q


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_every_example_robot_data_robot(robots, name):
    if name in CANNOT:
        with pytest.raises(wbik.WbikError, match=CANNOT[name]) as info:
            wbik.load_robot(name)
        assert name in str(info.value)
        return
    robot = robots(name) if name in registry_names() else wbik.load_robot(name)
    assert robot.nv > 0
    for shared in robot.shared_frame_names:  # a joint and a body frame of one name: the body
        assert robot.model.frames[robot.frame_id(shared)].type == pin.FrameType.BODY
    frame = end_frame(robot)
    fid = robot.frame_id(frame)
    rng = np.random.default_rng(7)

    # converged IK: a pose the frame has at a random configuration, from the default posture
    conf = wbik.Configuration(robot, random_q(robot, rng))
    goal = conf.frame_pose(fid).copy()
    result = wbik.solve_ik(robot, {frame: goal}, time_budget=0.2, seed=1)
    assert result.converged, (frame, result.residuals, result.iterations, result.restarts)
    assert np.all(np.isfinite(result.q)) and robot.limit_violation(result.q) == 0.0
    conf.update(result.q)
    assert np.linalg.norm(conf.frame_pose(fid).translation - goal.translation) < 1e-6

    # a short stack: the frame to where it is at a nearby configuration, under the limits
    q_near = pin.integrate(robot.model, robot.q0, rng.uniform(-0.1, 0.1, robot.nv))
    q_near[robot.limited_q] = np.clip(q_near[robot.limited_q], robot.lower, robot.upper)
    conf = wbik.Configuration(robot, q_near)
    task = wbik.FrameTask(robot, frame, gain=0.5)
    task.set_target_from_configuration(conf)
    posture = wbik.PostureTask(robot, weight=1e-6)
    stack = wbik.Stack(robot.nv, [task, posture],
                       [wbik.ConfigurationLimit(robot), wbik.VelocityLimit(robot)])
    solver = wbik.WeightedSolver(stack)
    conf = wbik.Configuration(robot)
    posture.set_target_from_configuration(conf)
    start = task.errors(conf)["error"]
    # (a few default postures are past a limit, as example-robot-data gives them: the
    # violation only shrinks then)
    violation = robot.limit_violation(conf.q)
    for _ in range(TICKS):
        dq = solver.solve(conf, DT)
        assert solver.report.ok, solver.report.status
        assert np.all(np.abs(dq) <= robot.velocity_limit * DT * (1 + 1e-9) + 1e-12)
        conf.integrate(dq)
        assert robot.limit_violation(conf.q) <= violation
        violation = robot.limit_violation(conf.q)
    assert np.all(np.isfinite(conf.q))
    assert task.errors(conf)["error"] < 0.5 * start + 1e-9, (frame, start)

    # self-collision avoidance: a posture task pulls toward a random configuration
    if name in NO_PAIRS:
        with pytest.raises(wbik.WbikError, match=NO_PAIRS[name]):
            wbik.CollisionScene(robot, [], self_collision=True)
        return
    check_self_collision_avoidance(robot, rng)


def check_self_collision_avoidance(robot: wbik.Robot, rng: np.random.Generator) -> None:
    """No enabled pair, recomputed with plain Pinocchio on the hulls at every tick, goes more
    than 1 mm below d_s (below where it starts, if deeper) while a posture task pulls toward a
    random configuration under collision avoidance (some robots' velocity limits, 1000 rad/s
    and more, let one step cross the influence distance and d_s at once)."""
    with warnings.catch_warnings():  # (the pairs touching at the default posture: left out)
        warnings.simplefilter("ignore")
        scene = wbik.CollisionScene(robot, [], self_collision=True)
    posture = wbik.PostureTask(robot, 1e-3)
    posture.set_target(robot.random_configuration(rng))
    qs = run_under_limits(robot, [posture], scene, DT, 1.0, TICKS, wbik.WeightedSolver)
    d = self_distances(robot, qs, scene.pair_names)
    floor = np.minimum(d[0], scene.safety_distance) - 1e-3
    worst = int(np.argmin((d - floor).min(axis=0)))
    assert np.all(d >= floor), (scene.pair_names[worst], d[:, worst])
