"""Collision avoidance, checked independently: every distance is recomputed from the written
trajectory with plain Pinocchio and Coal, and each guarded run has a twin without collision
avoidance that does collide (so the checks can fail)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

import wbik
from conftest import hull_geometry, run_under_limits, self_distances
from wbik.config.build import build_setup
from wbik.config.schema import CollisionTaskSpec, RobotSpec
from wbik.config.load import read_config
from wbik.loop import run_setup
from wbik.output import coordinate_names, write_trajectory
from wbik.resources import data_dir

CONFIGS = data_dir("configs")
TOLERANCE = 1e-3  # m below the safety distance that the issue allows


def run_config(name, tmp_path, edit=None):
    """Run a config in process (``edit`` changes the validated config first); the robot, the
    record and the trajectory read back from the written CSV (time, q per row)."""
    cfg, src = read_config(CONFIGS / name)
    if edit is not None:
        edit(cfg)
    setup = build_setup(cfg, src)
    record = run_setup(setup)
    path = tmp_path / "run.csv"
    write_trajectory(record, setup.robot, path)
    with path.open() as f:
        rows = list(csv.DictReader(f))
    names = [f"q.{n}" for n in coordinate_names(setup.robot)]
    t = np.array([float(r["time"]) for r in rows])
    qs = np.array([[float(r[n]) for n in names] for r in rows])
    return setup, record, t, qs


def distances_to(robot, qs, shape, placements):
    """Per q: the smallest distance of any moving robot collision hull (links fixed to the
    world cannot avoid anything and are not paired) to a Coal shape placed at placements[k]."""
    geometry, data = hull_geometry(robot), robot.model.createData()
    gdata = pin.GeometryData(geometry)
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    out = []
    for q, M in zip(qs, placements):
        pin.updateGeometryPlacements(robot.model, data, geometry, gdata, q)
        best = np.inf
        for i, g in enumerate(geometry.geometryObjects):
            if g.parentJoint == 0:
                continue
            result.clear()
            coal.distance(g.geometry, gdata.oMg[i], shape, M, request, result)
            best = min(best, result.min_distance)
        out.append(best)
    return np.array(out)


# ---- the rows ----------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["panda", "talos"])
def test_distance_rows_match_finite_differences_also_when_penetrating(robots, name):
    robot = robots(name)
    obstacles = [wbik.Obstacle("box", "box", pin.SE3(np.eye(3), np.array([0.3, 0.0, 0.6])),
                               size=[0.3, 0.3, 0.3])] if name == "panda" else []
    scene = wbik.CollisionScene(robot, obstacles, influence_distance=0.1)
    rng = np.random.default_rng(3)
    conf, moved = wbik.Configuration(robot), wbik.Configuration(robot)
    checked = penetrating = 0
    for _ in range(12):
        q = robot.random_configuration(rng)
        conf.update(q)
        D = scene.distances(conf)
        v = rng.standard_normal(robot.nv)
        eps = 1e-6
        moved.update(pin.integrate(robot.model, q, eps * v))
        ahead = scene.all_distances(moved)[D.pair]
        moved.update(pin.integrate(robot.model, q, -eps * v))
        behind = scene.all_distances(moved)[D.pair]
        fd = (ahead - behind) / (2 * eps)
        smooth = np.abs(ahead + behind - 2 * D.d) < 1e-9  # skip pairs at a feature switch
        assert np.allclose((D.rows @ v)[smooth], fd[smooth], atol=1e-5), name
        checked += int(np.sum(smooth))
        penetrating += int(np.sum(smooth & (D.d < 0)))
    assert checked > 20 and penetrating > 3  # the sign is checked where shapes overlap


@pytest.mark.parametrize("name", ["panda", "talos"])
def test_broad_phase_and_collision_filter_miss_no_pair_in_range(robots, name):
    """distances() (AABB tree, then Coal's collision test with the margin d_i) returns
    exactly the pairs that every pair's plain distance puts within d_i."""
    robot = robots(name)
    obstacles = [] if name == "talos" else [
        wbik.Obstacle("box", "box", pin.SE3(np.eye(3), np.array([0.4, 0, 0.5])),
                      size=[0.2, 0.3, 0.2]),
        wbik.Obstacle("floor", "plane", pin.SE3(np.eye(3), np.array([0, 0, 0.2]))),
        wbik.Obstacle("post", "capsule", pin.SE3(np.eye(3), np.array([0.3, 0.3, 0.5])),
                      radius=0.05, length=0.3),
        wbik.Obstacle("ball", "sphere", pin.SE3(np.eye(3), np.array([-0.3, 0.2, 0.6])),
                      radius=0.1),
        wbik.Obstacle("pipe", "cylinder", pin.SE3(pin.exp3(np.array([1.2, 0, 0])),
                                                  np.array([0.0, -0.4, 0.5])),
                      radius=0.04, length=0.8)]
    scene = wbik.CollisionScene(robot, obstacles)
    rng = np.random.default_rng(4)
    conf, found = wbik.Configuration(robot), 0
    for _ in range(25):
        conf.update(robot.random_configuration(rng))
        D = scene.distances(conf)
        every = scene.all_distances(conf)
        assert set(D.pair.tolist()) == set(np.flatnonzero(every < scene.influence_distance))
        assert np.allclose(D.d, every[D.pair], atol=1e-5)  # (GJK's tolerance: 1e-6)
        found += len(D)
    assert found > 100


# ---- panda and a wall --------------------------------------------------------------------
WALL = (coal.Box(0.04, 0.6, 0.6), pin.SE3(np.eye(3), np.array([0.52, 0.0, 0.55])))


def test_panda_stops_at_the_wall_and_its_twin_goes_through(robots, tmp_path):
    setup, record, t, qs = run_config("panda_obstacle.yaml", tmp_path)
    ds = setup.scene.safety_distance
    to_wall = distances_to(setup.robot, qs, WALL[0], [WALL[1]] * len(qs))
    assert to_wall.min() >= ds - TOLERANCE
    assert to_wall[-1] < ds + 0.003  # pressed against it: as close as the wall allows
    table = distances_to(setup.robot, qs[::20], coal.Halfspace(np.array([0, 0, 1.0]), 0.0),
                         [pin.SE3.Identity()] * len(qs[::20]))
    assert table.min() >= ds - TOLERANCE
    assert max(setup.robot.limit_violation(q) for q in qs) < 1e-8  # (the CSV's 9 digits)
    s = record.summary()
    assert s["collision"]["ticks_active"] > 0 and s["solver_failures"] == 0

    def no_collisions(cfg):
        cfg.collisions = None
    _, _, _, free = run_config("panda_obstacle.yaml", tmp_path, no_collisions)
    assert distances_to(setup.robot, free, WALL[0], [WALL[1]] * len(free)).min() < 0


# ---- TALOS, hands through each other and the torso ----------------------------------------
def hierarchy(cfg):
    for task in cfg.tasks:
        task.priority = 0 if task.name in ("left_foot", "right_foot") else 1
        if task.type == "posture":
            task.priority = 2
    cfg.solver.type = "hierarchical"


@pytest.mark.parametrize("solver", ["weighted", "hierarchical"])
def test_talos_hands_never_cross_any_enabled_pair(tmp_path, solver):
    setup, record, t, qs = run_config("talos_self_collision.yaml", tmp_path,
                                      hierarchy if solver == "hierarchical" else None)
    robot, scene = setup.robot, setup.scene
    d = self_distances(robot, qs, scene.pair_names)
    assert d.min() >= scene.safety_distance - TOLERANCE, scene.pair_names[d.min(0).argmin()]
    assert max(robot.limit_violation(q) for q in qs) < 1e-8  # (the CSV's 9 digits)
    data = robot.model.createData()
    for foot in ("left_sole_link", "right_sole_link"):
        f = robot.model.getFrameId(foot)
        pin.framesForwardKinematics(robot.model, data, qs[0])
        start = data.oMf[f].copy()
        for q in qs:
            pin.framesForwardKinematics(robot.model, data, q)
            assert np.linalg.norm(data.oMf[f].translation - start.translation) < 1e-4, foot
    assert record.summary()["solver_failures"] == 0
    if solver == "weighted":  # the twin without avoidance: the hands go through
        def no_collisions(cfg):
            cfg.collisions = None
        _, _, _, free = run_config("talos_self_collision.yaml", tmp_path, no_collisions)
        assert self_distances(robot, free[::10], scene.pair_names).min() < 0


def full_speed(cfg):
    """The config at 100 Hz with full velocity limits, the hands four times as eager: the
    right forearm comes to rest on the torso (base_link_0/arm_right_5_link_0)."""
    cfg.dt, cfg.duration = 0.01, 3.5
    cfg.constraints.velocity_limits.scale = 1.0
    for task in cfg.tasks:
        if task.name in ("left_hand", "right_hand"):
            task.gain = 1.0


def test_a_forearm_resting_on_the_torso_does_not_hold_the_robot_still(tmp_path):
    """A pair at rest against a contact is pushed back out to the rows' aim. Rows that only
    held it where it was, 0.2 mm inside d_s at the step check's floor, stalled this run (on
    the Python path: 104 of 350 steps cut to under 1 %, the right hand 54.7 mm short), since
    the step closes such a pair to second order and the check then refuses every fraction."""
    setup, record, t, qs = run_config("talos_self_collision.yaml", tmp_path, full_speed)
    robot, scene = setup.robot, setup.scene
    fractions = np.array(record.collision.step_fractions)
    assert fractions.min() >= 0.01 and np.sum(fractions < 1) <= 10
    d = self_distances(robot, qs, scene.pair_names)
    assert d.min() >= scene.safety_distance - TOLERANCE, scene.pair_names[d.min(0).argmin()]
    assert max(robot.limit_violation(q) for q in qs) < 1e-8
    assert record.summary()["solver_failures"] == 0
    # each hand as near its final target as the other hand and the torso let it (the
    # targets go through them): computed from the written trajectory
    data = robot.model.createData()
    for hand, offset in (("gripper_left_base_link", [-0.05, -0.6, 0.05]),
                         ("gripper_right_base_link", [-0.05, 0.6, 0.0])):
        f = robot.model.getFrameId(hand)
        pin.framesForwardKinematics(robot.model, data, qs[0])
        target = data.oMf[f].translation + offset
        pin.framesForwardKinematics(robot.model, data, qs[-1])
        assert np.linalg.norm(data.oMf[f].translation - target) < 0.045, hand


# ---- a moving ball, and a start inside the safety distance ---------------------------------
def ball_centre(t):
    """The ball of panda_moving_obstacle.yaml: waits 0.5 s, then crosses at constant speed."""
    s = np.clip((t - 0.5) / 3.0, 0.0, 1.0)
    return np.array([0.31, -0.4 + 0.8 * s, 0.62])


def test_moving_ball_is_avoided_and_its_twin_hits(tmp_path):
    setup, record, t, qs = run_config("panda_moving_obstacle.yaml", tmp_path)
    ball = coal.Sphere(0.05)
    where = [pin.SE3(np.eye(3), ball_centre(tk)) for tk in t]
    d = distances_to(setup.robot, qs, ball, where)
    assert d.min() >= setup.scene.safety_distance - TOLERANCE
    hand = setup.stack.task("hand")
    assert record.errors["hand"]["position_error"][-1] < 1e-3  # back once the ball passed
    assert max(record.errors["hand"]["position_error"]) > 0.05  # it did give way
    assert hand is not None

    def no_collisions(cfg):
        cfg.collisions = None
    _, _, t2, free = run_config("panda_moving_obstacle.yaml", tmp_path, no_collisions)
    assert distances_to(setup.robot, free, ball, [pin.SE3(np.eye(3), ball_centre(tk))
                                                  for tk in t2]).min() < 0


def test_a_start_inside_the_safety_distance_recovers_with_the_relaxation_reported(tmp_path):
    def ball_on_the_hand(cfg):
        ball = cfg.collisions.obstacles[0]
        ball.motion, ball.position = None, [0.31, 0.0, 0.43]  # overlaps the hand
        cfg.constraints.velocity_limits.scale = 0.05  # too slow to get out at once
        cfg.duration = 2.0
    setup, record, t, qs = run_config("panda_moving_obstacle.yaml", tmp_path, ball_on_the_hand)
    s = record.summary()
    d = distances_to(setup.robot, qs, coal.Sphere(0.05),
                     [pin.SE3(np.eye(3), np.array([0.31, 0.0, 0.43]))] * len(qs))
    assert d[0] < 0  # starts in collision
    assert s["solver_failures"] == 0
    assert s["ticks_relaxed"] > 0 and s["collision"]["ticks_relaxed"] == s["ticks_relaxed"]
    assert s["relaxed"][0]["rows"] and all(v > 0 for v in s["relaxed"][0]["rows"].values())
    assert np.all(np.diff(d) > -1e-6)  # never deeper
    assert d[-1] >= setup.scene.safety_distance - TOLERANCE  # and out


def test_a_pair_inside_its_margin_that_cannot_be_pushed_out_is_held_not_relaxed(
        tmp_path, monkeypatch):
    """The rows push a pair between d_s and the aim (d_s + 2 mm) back out to the aim. When
    the velocity limits cannot do that, the solvers drop the push (the firm rows: that pair
    may only not close) before elastic mode, which would put the push above every task; the
    twin without firm rows relaxes at every tick."""
    def ball_near_the_hand(cfg):
        ball = cfg.collisions.obstacles[0]
        ball.motion, ball.position = None, [0.31, 0.0, 0.4164]  # 11 mm below the hand
        cfg.constraints.velocity_limits.scale = 0.002  # too slow to push it out at once
        cfg.duration = 0.25

    def run():
        setup, record, t, qs = run_config("panda_moving_obstacle.yaml", tmp_path,
                                          ball_near_the_hand)
        d = distances_to(setup.robot, qs, coal.Sphere(0.05),
                         [pin.SE3(np.eye(3), np.array([0.31, 0.0, 0.4164]))] * len(qs))
        return setup, record.summary(), qs, d
    setup, s, qs, d = run()
    avoidance = next(c for c in setup.stack.constraints
                     if isinstance(c, wbik.CollisionAvoidance))
    assert setup.scene.safety_distance < d[0] < avoidance.aim  # (the premise)
    assert s["solver_failures"] == 0 and s["ticks_relaxed"] == 0
    assert np.all(np.diff(d) > -1e-7) and d[-1] - d[0] < 1e-3  # held there (or slowly out)
    assert max(setup.robot.limit_violation(q) for q in qs) < 1e-8

    import wbik.solvers.elastic as elastic
    monkeypatch.setattr(elastic, "firm_rows", lambda rows: None)
    _, twin, _, _ = run()
    assert twin["solver_failures"] == 0 and twin["ticks_relaxed"] >= (len(d) - 1) // 2


def test_each_pair_aims_at_the_rows_aim_or_nearer_where_it_starts(robots):
    """A pair's aim: the rows' (d_s + 2 mm), its distance at the default posture if nearer,
    d_s if it starts inside; the rows' aim where Coal gave no distance."""
    scene = wbik.CollisionScene(robots("talos"), include=[["leg_left_3_link",
                                                          "leg_right_3_link"]])
    k = scene.pair_names.index("leg_left_3_link_0/leg_right_3_link_0")
    ds = scene.safety_distance
    avoidance = wbik.CollisionAvoidance(scene)
    aims = avoidance.aims
    assert np.isclose(aims[k], 0.01185, atol=1e-5)  # the thighs at half sitting
    assert np.all((aims >= ds) & (aims <= avoidance.aim))
    far = scene.default_distances >= avoidance.aim
    assert np.any(far) and np.all(aims[far] == avoidance.aim)
    scene.default_distances[k], scene.default_distances[k - 1] = np.nan, 0.004
    assert wbik.CollisionAvoidance(scene).aims[k] == avoidance.aim
    assert wbik.CollisionAvoidance(scene).aims[k - 1] == ds


def legs_inside(cfg):
    """TALOS's thighs start 11.85 mm apart at half sitting: inside a 14 mm safety distance
    (the pair is watched although it starts there, since it is included by name)."""
    cfg.collisions.safety_distance = 0.014
    cfg.collisions.include = [["leg_left_3_link", "leg_right_3_link"]]
    cfg.duration = 0.5


@pytest.mark.parametrize("solver", ["weighted", "hierarchical"])
def test_a_humanoid_start_inside_the_safety_distance_recovers_on_daqp(tmp_path, solver):
    """Elastic mode on TALOS, whose feet weigh 1e5: daqp failed on its one weighted QP
    (every tick a solver failure); it now solves the least violation, then the tasks."""
    def edit(cfg):
        legs_inside(cfg)
        if solver == "hierarchical":
            hierarchy(cfg)
    setup, record, t, qs = run_config("talos_self_collision.yaml", tmp_path, edit)
    assert setup.solver.backend.name == "daqp"
    s = record.summary()
    assert s["solver_failures"] == 0
    assert s["ticks_relaxed"] > 0 and s["collision"]["ticks_relaxed"] == s["ticks_relaxed"]
    pair = "leg_left_3_link_0/leg_right_3_link_0"
    d = self_distances(setup.robot, qs, [pair])[:, 0]
    assert d[0] < setup.scene.safety_distance - TOLERANCE  # starts inside
    assert np.all(np.diff(d) > -1e-6)  # never deeper
    # it opens (by 0.23 mm here, the feet given up for it: least violation first), then is
    # held still by the one-row limitation (docs/config.md)
    assert d[-1] > d[0] + 1e-4
    assert max(setup.robot.limit_violation(q) for q in qs) < 1e-8
    if solver == "weighted":  # the twin without avoidance: the thighs stay where they are
        def no_collisions(cfg):
            legs_inside(cfg)
            cfg.collisions = None
        _, _, _, free = run_config("talos_self_collision.yaml", tmp_path, no_collisions)
        assert self_distances(setup.robot, free[-1:], [pair])[0, 0] < d[0] + 1e-4


# ---- converged IK ----------------------------------------------------------------------
def test_ik_rejects_solutions_in_collision(robots):
    robot = robots("panda")
    wall = wbik.Obstacle("wall", "box", WALL[1], size=[0.04, 0.6, 0.6])
    scene = wbik.CollisionScene(robot, [wall])
    conf = wbik.Configuration(robot)
    R = conf.frame_pose(robot.frame_id("panda_hand")).rotation
    behind = wbik.solve_ik(robot, {"panda_hand": pin.SE3(R, np.array([0.6, 0.0, 0.55]))},
                           collisions=scene, time_budget=0.05)
    assert not behind.converged  # only reachable through the wall
    assert wbik.solve_ik(robot, {"panda_hand": pin.SE3(R, np.array([0.6, 0.0, 0.55]))},
                         time_budget=0.05).converged  # (without the wall it is)
    front = wbik.solve_ik(robot, {"panda_hand": pin.SE3(R, np.array([0.38, 0.1, 0.45]))},
                          collisions=scene, time_budget=0.05)
    assert front.converged
    d = distances_to(robot, [front.q], WALL[0], [WALL[1]])[0]
    assert d >= scene.safety_distance - 1e-4


# ---- the soft cost -----------------------------------------------------------------------
def test_collision_task_jacobian_and_meaning(robots):
    robot = robots("panda")
    ball = wbik.Obstacle("ball", "sphere", pin.SE3(np.eye(3), np.array([0.31, 0.0, 0.40])),
                         radius=0.05)
    scene = wbik.CollisionScene(robot, [ball], self_collision=False, influence_distance=0.1)
    task = wbik.CollisionTask(scene, margin=0.05)
    conf = wbik.Configuration(robot)
    e, J = task.evaluate(conf)
    assert e[0] > 0  # the hand is within the margin of the ball
    v = np.random.default_rng(0).standard_normal(robot.nv)
    ahead = task.evaluate(wbik.Configuration(robot, pin.integrate(robot.model, conf.q, 1e-6 * v)))
    assert np.isclose((J @ v)[0], (ahead[0][0] - e[0]) / 1e-6, rtol=1e-3, atol=1e-4)
    far = wbik.CollisionScene(robot, [wbik.Obstacle("far", "sphere", pin.SE3(
        np.eye(3), np.array([3.0, 0, 0])), radius=0.1)], self_collision=False)
    assert wbik.CollisionTask(far).evaluate(conf)[0][0] == 0.0


# ---- bad input ---------------------------------------------------------------------------
BAD = {
    "missing_mesh": ("obstacles: [{name: m, type: mesh, file: nowhere.stl}]",
                     "collisions.obstacles[0].file", "mesh file not found"),
    "negative_size": ("obstacles: [{name: b, type: box, size: [0.1, -0.1, 0.1]}]",
                      "collisions.obstacles[0].size", "greater than 0"),
    "influence_inside_safety": ("safety_distance: 0.05\n  influence_distance: 0.02",
                                "collisions", "must be greater than safety_distance"),
    "unknown_link": ("include: [[panda_link3, panda_lnk5]]", "collisions", "panda_link5"),
    "unreadable_mesh": ("obstacles: [{name: m, type: mesh, file: stack.yaml}]",
                        "collisions.obstacles[0].file", "cannot read mesh"),
    "nan_position": ("obstacles: [{name: a, type: sphere, radius: 0.1, position: [1, 0, .nan]}]",
                     "collisions.obstacles[0].position[2]", "finite"),
    "duplicate_obstacles": ("obstacles: [{name: a, type: sphere, radius: 0.1}, "
                            "{name: a, type: sphere, radius: 0.2}]", "collisions", "unique"),
}


def wbik_check(tmp_path, text: str):
    """`wbik check` on a task-stack file with this text."""
    path = tmp_path / "stack.yaml"
    path.write_text(text)
    return subprocess.run([sys.executable, "-m", "wbik", "check", str(path)],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_collision_input_exits_2_before_the_run(tmp_path, case):
    block, where, message = BAD[case]
    res = wbik_check(tmp_path, f"robot: panda\ntasks: [{{type: posture}}]\ncollisions:\n"
                               f"  {block}\n")
    assert res.returncode == 2, res.stderr
    assert where in res.stderr and message in res.stderr, res.stderr
    assert "Traceback" not in res.stderr


def test_a_collision_gain_that_is_not_a_positive_number_is_a_clear_error(robots):
    """At construction and when set later (the kernel's rows are then made anew with it)."""
    scene = wbik.CollisionScene(robots("panda"), [wbik.Obstacle(
        "ball", "sphere", pin.SE3(np.eye(3), np.array([0.4, 0.0, 0.5])), radius=0.1)])
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(wbik.WbikError, match="collision gain must be > 0"):
            wbik.CollisionAvoidance(scene, gain=bad)
    avoidance = wbik.CollisionAvoidance(scene, gain=2.0)
    with pytest.raises(wbik.WbikError, match="collision gain must be > 0"):
        avoidance.gain = -0.5
    assert avoidance.gain == 2.0


def test_classical_solver_refuses_collision_rows(tmp_path):
    res = wbik_check(tmp_path, "robot: panda\ntasks: [{type: posture}]\n"
                               "solver: {type: classical}\ncollisions: {self: true}\n")
    assert res.returncode == 2 and "classical solver cannot hold" in res.stderr, res.stderr


def test_wbik_ik_with_self_collision_checks_the_solution(robots):
    res = subprocess.run([sys.executable, "-m", "wbik", "ik", "talos", "--frame", "left_hand",
                          "--position", "0.3", "0.3", "0.9", "--self-collision", "--json",
                          "--time-budget", "200"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    robot = robots("talos")
    scene = wbik.CollisionScene(robot)
    d = self_distances(robot, [np.array(out["q"])], scene.pair_names)
    assert d.min() >= scene.safety_distance - 1e-4


# ---- every obstacle shape, fixed or carried ------------------------------------------------
def mesh_file():
    """An STL that example-robot-data ships (the panda's hand)."""
    import example_robot_data
    root = Path(example_robot_data.getModelPath("panda_description/urdf/panda.urdf"))
    found = sorted(root.glob("**/panda_description/meshes/collision/hand.stl"))
    if not found:
        pytest.skip("no panda hand STL in example-robot-data")
    return found[0]


SHAPES = {
    "box": ({"size": [0.1, 0.2, 0.3]}, lambda: coal.Box(0.1, 0.2, 0.3)),
    "sphere": ({"radius": 0.08}, lambda: coal.Sphere(0.08)),
    "cylinder": ({"radius": 0.05, "length": 0.3}, lambda: coal.Cylinder(0.05, 0.3)),
    "capsule": ({"radius": 0.05, "length": 0.3}, lambda: coal.Capsule(0.05, 0.3)),
}


@pytest.mark.parametrize("shape", [*SHAPES, "plane", "mesh"])
def test_obstacle_distances_match_coal_for_every_shape(robots, shape):
    robot = robots("panda")
    pose = pin.SE3(pin.exp3(np.array([0.2, -0.3, 0.1])), np.array([0.45, 0.1, 0.45]))
    if shape in SHAPES:
        kwargs, reference = SHAPES[shape][0], SHAPES[shape][1]()
    elif shape == "plane":
        kwargs, reference = {"normal": [0, 0, 1]}, coal.Halfspace(np.array([0, 0, 1.0]), 0.0)
        pose = pin.SE3(np.eye(3), np.array([0, 0, 0.35]))
    else:
        path = mesh_file()
        kwargs = {"file": str(path)}
        mesh = coal.MeshLoader().load(str(path), np.ones(3))
        mesh.buildConvexHull(True, "Qt")
        reference = mesh.convex
    obstacle = wbik.Obstacle("o", shape, pose, **kwargs)
    scene = wbik.CollisionScene(robot, [obstacle], self_collision=False,
                                influence_distance=0.3)
    rng = np.random.default_rng(1)
    conf = wbik.Configuration(robot)
    for _ in range(5):
        q = robot.random_configuration(rng)
        conf.update(q)
        D = scene.distances(conf)
        expected = distances_to(robot, [q], reference, [pose])[0]
        got = D.d.min() if len(D) else np.inf
        if expected < 0.3:
            assert np.isclose(got, expected, atol=1e-6), (shape, got, expected)
        else:
            assert got == np.inf


def test_carried_obstacle_moves_with_its_frame(robots):
    """A tool held by the hand: it follows the hand, and is not paired with the hand."""
    robot = robots("panda")
    offset = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.15]))
    tool = wbik.Obstacle("tool", "capsule", offset, radius=0.02, length=0.1, frame="panda_hand")
    scene = wbik.CollisionScene(robot, [tool], self_collision=False, influence_distance=1.0)
    hand_link = robot.model.frames[robot.frame_id("panda_hand")].parentJoint
    assert all(scene.geometry.geometryObjects[a].parentJoint != hand_link
               for a, _ in scene.pairs)
    conf = wbik.Configuration(robot, robot.random_configuration(np.random.default_rng(2)))
    scene.distances(conf)
    index = scene.obstacle_geometries()[0][1]
    expected = conf.frame_pose(robot.frame_id("panda_hand")) * offset
    assert np.allclose(scene.geometry_data.oMg[index].homogeneous, expected.homogeneous)


def test_gain_that_could_jump_the_safety_distance_in_one_tick_is_refused(tmp_path):
    """The damper's allowed closing per tick, gain * dt, must stay within the span the rows
    have (a peer that divides by dt lets a pair close many times its margin in one tick)."""
    res = wbik_check(tmp_path, "robot: panda\ndt: 0.1\ntasks: [{type: posture}]\ncollisions: "
                               "{gain: 1.0, safety_distance: 0.01, influence_distance: 0.05}\n")
    assert res.returncode == 2 and "could cross the safety distance" in res.stderr, res.stderr


@pytest.mark.parametrize("solver", [wbik.WeightedSolver, wbik.HierarchicalSolver])
def test_a_long_step_never_carries_a_pair_from_out_of_range_through_the_safety_distance(
        robots, solver):
    """At 10 Hz the panda's hand moves ~10 cm a tick: from beyond the influence distance it
    could cross a thin wall within one tick, with no row to stop it. The step check must see
    every pair a step may bring below d_s, not only those near it at the start."""
    robot = robots("panda")
    hand_id = robot.frame_id("panda_hand")
    start = wbik.Configuration(robot).frame_pose(hand_id).translation.copy()
    wall = (coal.Box(0.6, 0.01, 0.6), pin.SE3(np.eye(3), start + [0.0, 0.25, 0.0]))
    dt, gain = 0.1, 0.3  # (gain x dt within the rows' span: the check_dt guard passes)

    def run(avoid):
        hand = wbik.FrameTask(robot, "panda_hand", 1.0, 0.0, gain=1.0)
        hand.set_target(pin.SE3(np.eye(3), start + [0.0, 0.5, 0.0]))  # behind the wall
        posture = wbik.PostureTask(robot, 1e-3)
        posture.set_target_from_configuration(wbik.Configuration(robot))
        scene = wbik.CollisionScene(robot, [wbik.Obstacle("wall", "box", wall[1],
                                                          size=[0.6, 0.01, 0.6])],
                                    self_collision=False) if avoid else None
        qs = run_under_limits(robot, [hand, posture], scene, dt, gain, 30, solver)
        return qs, distances_to(robot, qs, wall[0], [wall[1]] * len(qs))

    qs, d = run(avoid=True)
    assert d[0] > 0.05 and d.min() >= 0.01 - TOLERANCE, d.min()
    assert d[-1] < 0.01 + 0.005  # pressed against the wall, not held back by the check
    assert max(robot.limit_violation(q) for q in qs) == 0.0
    _, free = run(avoid=False)
    assert free.min() < 0  # the twin goes through the wall


def test_a_long_step_never_carries_a_self_collision_pair_through_the_safety_distance(robots):
    """example-robot-data's quadruped gives its joints velocity limits of 1000 rad/s and
    more: a posture task alone swings a leg through the base within a tick. Every enabled
    pair, recomputed with plain Pinocchio, stays above d_s; the twin without the constraint
    crosses it."""
    robot = robots("quadruped")
    scene = wbik.CollisionScene(robot, [], self_collision=True)
    pairs = scene.pair_names
    target = robot.random_configuration(np.random.default_rng(0))

    def run(avoid):
        posture = wbik.PostureTask(robot, 1e-3)
        posture.set_target(target)
        qs = run_under_limits(robot, [posture], scene if avoid else None, 0.01, 1.0, 30,
                        wbik.WeightedSolver)
        error = np.linalg.norm(qs[:, 7:] - target[7:], axis=1)  # (the joints')
        return self_distances(robot, qs, pairs).min(), error[0], error[-1]

    closest, start, end = run(avoid=True)
    assert closest >= scene.safety_distance - TOLERANCE
    # the step refused where a shorter one is safe would hold the robot still (its halves)
    assert end < 0.5 * start, (start, end)
    assert run(avoid=False)[0] < 0


def test_soft_collision_cost_keeps_the_hand_off_the_wall(tmp_path):
    """hard: false and a collision task: a cost instead of the rows; it still keeps the hand
    clearly farther from the wall than the run without it."""
    def soft(cfg):
        cfg.collisions.hard = False
        cfg.tasks.append(CollisionTaskSpec(type="collision", margin=0.05, weight=100.0))
    setup, record, _, qs = run_config("panda_obstacle.yaml", tmp_path, soft)
    assert not setup.stack.has_rows
    d = distances_to(setup.robot, qs[::10], WALL[0], [WALL[1]] * len(qs[::10]))

    def no_collisions(cfg):
        cfg.collisions = None
    _, _, _, free = run_config("panda_obstacle.yaml", tmp_path, no_collisions)
    d_free = distances_to(setup.robot, free[::10], WALL[0], [WALL[1]] * len(free[::10]))
    assert d.min() > d_free.min() + 0.05


# ---- every back end, every output ----------------------------------------------------------
@pytest.mark.parametrize("backend", ["proxsuite", "quadprog"])
def test_back_ends_agree_on_collision_rows(robots, backend):
    """The same ticks of panda_obstacle.yaml (rows active against the wall) with daqp and
    another back end give the same steps."""
    def with_backend(name):
        def edit(cfg):
            cfg.solver.backend = name
            cfg.duration = 1.5
        return edit
    cfg, src = read_config(CONFIGS / "panda_obstacle.yaml")
    with_backend("daqp")(cfg)
    ref = build_setup(cfg, src)
    cfg, src = read_config(CONFIGS / "panda_obstacle.yaml")
    with_backend(backend)(cfg)
    other = build_setup(cfg, src)
    active = 0
    for k in range(1, 301):
        for s in (ref, other):
            s.on_tick(k * s.dt, s.configuration)
        dq_ref = ref.solver.solve(ref.configuration, ref.dt)
        dq = other.solver.solve(ref.configuration, ref.dt)  # at the same configuration
        rows = ref.stack.qp.constraints
        assert np.all(rows.C @ dq >= rows.l - 1e-8), k  # every row holds
        assert np.allclose(dq, dq_ref, atol=1e-6), (k, np.abs(dq - dq_ref).max())
        active += ref.stack.constraints[-1].active_rows(dq_ref) > 0
        ref.configuration.integrate(dq_ref)
    assert active > 50


@pytest.mark.parametrize("solver", ["weighted", "hierarchical"])
def test_relaxed_rows_are_reported_per_level(solver):
    """A start inside the safety distance at low speed: the first tick relaxes the ball's
    rows, in the step report and in levels()."""
    cfg, src = read_config(CONFIGS / "panda_moving_obstacle.yaml")
    ball = cfg.collisions.obstacles[0]
    ball.motion, ball.position = None, [0.31, 0.0, 0.43]
    cfg.constraints.velocity_limits.scale = 0.05
    if solver == "hierarchical":
        cfg.tasks[1].priority = 1
        cfg.solver.type = "hierarchical"
    s = build_setup(cfg, src)
    s.solver.solve(s.configuration, s.dt)
    relaxed = s.solver.report.relaxed
    assert relaxed and all("obstacle:ball" in name for name in relaxed)
    assert s.solver.report.ok and s.solver.report.status == "relaxed"
    levels = s.solver.levels()
    assert levels[0].relaxed == relaxed
    assert all(not lv.relaxed for lv in levels[1:])  # the levels below keep to it


def test_out_and_plot_carry_the_distances(tmp_path):
    out, png = tmp_path / "run.csv", tmp_path / "run.png"
    res = subprocess.run([sys.executable, "-m", "wbik", "run", str(CONFIGS / "panda_obstacle.yaml"),
                          "--duration", "0.5", "--out", str(out), "--plot", str(png), "--quiet"],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    with out.open() as f:
        rows = list(csv.DictReader(f))
    d = [float(r["collision.min_distance"]) for r in rows]
    assert len(d) == 101 and all(np.isnan(v) or v >= 0.009 for v in d)
    assert any(not np.isnan(v) for v in d)
    assert png.stat().st_size > 10_000


def test_a_run_with_a_generated_srdf_has_no_self_collision(tmp_path):
    """wbik srdf's file in place of the shipped one: the TALOS run keeps every pair it
    enables at the safety distance (checked independently), and its twin without avoidance
    does collide on those pairs."""
    srdf = tmp_path / "talos.srdf"
    wbik.collision.generate_srdf("talos", 300, out=srdf, seed=2, jobs=1)

    def generated(cfg):
        cfg.robot = RobotSpec(name="talos", srdf=str(srdf))
        cfg.duration = 2.0
    setup, _, _, qs = run_config("talos_self_collision.yaml", tmp_path, generated)
    assert setup.robot.srdf == str(srdf)
    scene = setup.scene
    d = self_distances(setup.robot, qs, scene.pair_names)
    assert d.min() >= scene.safety_distance - TOLERANCE, scene.pair_names[d.min(0).argmin()]

    def without(cfg):
        generated(cfg)
        cfg.collisions = None
    _, _, _, free = run_config("talos_self_collision.yaml", tmp_path, without)
    assert self_distances(setup.robot, free[::10], scene.pair_names).min() < 0
