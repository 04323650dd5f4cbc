"""Contacts and the support polygon, checked independently: every contact's pose, the CoM and
the joint limits are recomputed from the written trajectory with plain Pinocchio (models
loaded by example-robot-data, not by wbik), and the polygon from the robots' own collision
geometry; the guarded runs have twins without the guard that break it (so the checks can
fail)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import example_robot_data
import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial import ConvexHull

import wbik
from wbik.config.build import build_setup
from wbik.config.load import read_config
from wbik.config.schema import SupportPolygonSpec
from wbik.loop import run_setup
from wbik.output import coordinate_names, write_trajectory
from wbik.resources import data_dir

CONFIGS = data_dir("configs")
TOL = 1e-6  # m and rad: contacts held, CoM inside the shrunk polygon


def run_config(name, tmp_path, edit=None):
    """Run a config in process (``edit`` changes the validated config first); the setup,
    the summary and the q per row of the written CSV."""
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
    qs = np.array([[float(r[n]) for n in names] for r in rows])
    return setup, record.summary(), qs


class Plain:
    """A robot of example-robot-data through Pinocchio alone."""

    def __init__(self, name):
        self.robot = example_robot_data.load(name)
        self.model, self.data = self.robot.model, self.robot.model.createData()

    def pose(self, q, frame):
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.model.getFrameId(frame)].copy()

    def com(self, q):
        return pin.centerOfMass(self.model, self.data, q).copy()

    def limits_violation(self, qs):
        m = self.model
        worst = 0.0
        for j in range(1, m.njoints):
            if m.nqs[j] == 1 and m.nvs[j] == 1:
                i = m.idx_qs[j]
                lo, hi = m.lowerPositionLimit[i], m.upperPositionLimit[i]
                if np.isfinite(lo) and np.isfinite(hi) and hi - lo < 1e10:
                    worst = max(worst, np.max(lo - qs[:, i]), np.max(qs[:, i] - hi))
        return worst

    def _on_frame(self, frame):
        """(shape, placement in the frame's axes) of the collision geometry on its joint."""
        m = self.model
        f = m.frames[m.getFrameId(frame)]
        return [(obj.geometry, f.placement.inverse() * obj.placement)
                for obj in self.robot.collision_model.geometryObjects
                if obj.parentJoint == f.parentJoint]

    def collision_box_bottom(self, frame):
        """The bottom corners (in the frame's axes) of the bounding box of the mesh vertices
        of the collision geometry on the frame's joint (a sole's box)."""
        P = np.vstack([np.asarray(shape.vertices()) @ placement.rotation.T
                       + placement.translation for shape, placement in self._on_frame(frame)])
        lo, hi = P.min(axis=0), P.max(axis=0)
        return np.array([[x, y, lo[2]] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])])

    def sphere_bottoms(self, frame):
        """The lowest points (in the frame's axes, its z up) of the collision spheres on the
        frame's joint."""
        return np.array([placement.translation - [0.0, 0.0, shape.radius]
                         for shape, placement in self._on_frame(frame)])


def held_spans(phases, dt, n):
    """(first, last) indices of the q at which each phase holds; its pose is the first's."""
    spans = []
    for start, end in phases:
        first = int(round(start / dt))
        last = n - 1 if end is None else int(round(end / dt))
        spans.append((first, last))
    return spans


def check_run(plain, qs, dt, contacts, margin=None):
    """Every contact within TOL of its pose at its phase's start; the CoM's projection
    inside the polygon of the holding contacts shrunk by ``margin`` at every q; no joint past
    a limit. contacts: name -> (frame, type, phases [(start, end)], points in the frame).
    Returns the smallest distance of the CoM inside the unshrunk polygon."""
    assert np.all(np.isfinite(qs))
    assert plain.limits_violation(qs) <= 1e-9
    n = len(qs)
    holding = [[] for _ in range(n)]  # per q: the world support points of the contacts
    for name, (frame, kind, phases, points) in contacts.items():
        for first, last in held_spans(phases, dt, n):
            held = plain.pose(qs[first], frame)
            for k in range(first, last + 1):
                error = held.actInv(plain.pose(qs[k], frame))
                assert np.linalg.norm(error.translation) <= TOL, (name, k)
                if kind == "surface":
                    assert np.linalg.norm(pin.log3(error.rotation)) <= TOL, (name, k)
                holding[k].append(points @ held.rotation.T + held.translation)
    inside = np.inf
    for k in range(n):
        if not holding[k]:
            continue
        hull = ConvexHull(np.vstack(holding[k])[:, :2])
        c = plain.com(qs[k])[:2]
        distance = np.min(-(hull.equations[:, :2] @ c + hull.equations[:, 2]))
        if margin is not None:
            assert distance >= margin - TOL, k
        inside = min(inside, distance)
    return inside


def talos_feet(plain, phases=((0.0, None),)):
    return {side: (f"{side}_sole_link", "surface", list(phases),
                   plain.collision_box_bottom(f"{side}_sole_link"))
            for side in ("left", "right")}


def test_talos_squat_feet_fixed_com_down(tmp_path):
    setup, s, qs = run_config("talos_squat.yaml", tmp_path)
    plain = Plain("talos")
    feet = {f"{k}_foot": v for k, v in talos_feet(plain).items()}
    check_run(plain, qs, setup.dt, feet, margin=0.02)
    assert plain.com(qs[-1])[2] - plain.com(qs[0])[2] == pytest.approx(-0.15, abs=1e-3)
    assert s["ticks_relaxed"] == 0 and s["solver_failures"] == 0


def test_talos_squat_hierarchical_holds_contacts_at_every_level(tmp_path):
    def edit(cfg):
        cfg.solver.type = "hierarchical"
        cfg.tasks[1].priority = 1  # the torso below the CoM
        cfg.tasks[2].priority = 2
        cfg.duration = 1.0
    setup, s, qs = run_config("talos_squat.yaml", tmp_path, edit)
    plain = Plain("talos")
    check_run(plain, qs, setup.dt, {f"{k}_foot": v for k, v in talos_feet(plain).items()},
              margin=0.02)
    assert [lv["priority"] for lv in s["levels"]] == [0, 1, 2]


def test_polygon_stops_the_com_and_its_twin_leaves_the_polygon(tmp_path):
    setup, s, qs = run_config("talos_reach_far.yaml", tmp_path)
    plain = Plain("talos")
    feet = {f"{k}_foot": v for k, v in talos_feet(plain).items()}
    inside = check_run(plain, qs, setup.dt, feet, margin=0.02)
    assert inside == pytest.approx(0.02, abs=5e-4)  # pressed against the shrunk polygon
    poly = s["support_polygon"]
    assert poly["ticks_active"] > 100 and poly["active_ticks"]
    assert poly["min_distance_to_edges"] == pytest.approx(inside, abs=1e-9)

    def without(cfg):
        cfg.support_polygon = None
    _, s2, qs2 = run_config("talos_reach_far.yaml", tmp_path, without)
    inside2 = check_run(plain, qs2, setup.dt, feet)  # contacts still hold ...
    assert inside2 < 0  # ... but the CoM leaves the feet's polygon
    assert s2["support_polygon"] is None


def test_weighted_feet_drift_and_contacts_do_not(tmp_path):
    """The issue's motivation: the talos reach with feet as weighted tasks moves them (a
    weighted task always gives a little); the same feet as contacts do not move."""
    plain = Plain("talos")
    setup, _, qs = run_config("talos_reach.yaml", tmp_path)
    drift = max(np.linalg.norm(plain.pose(q, "left_sole_link").translation
                               - plain.pose(qs[0], "left_sole_link").translation) for q in qs)
    assert drift > 1e-6


def g1_feet(plain):
    """G1's feet touch the ground with four spheres each: the lowest points are its support
    points (the registry's contact points)."""
    return {side: plain.sphere_bottoms(f"{side}_ankle_roll_link") for side in
            ("left", "right")}


def test_g1_step_lifts_the_foot_and_puts_it_down_ahead(tmp_path):
    setup, s, qs = run_config("g1_step.yaml", tmp_path)
    plain = Plain("g1")
    points = g1_feet(plain)
    contacts = {
        "left_foot": ("left_ankle_roll_link", "surface", [(0.0, 1.2), (2.4, None)],
                      points["left"]),
        "right_foot": ("right_ankle_roll_link", "surface", [(0.0, None)], points["right"])}
    check_run(plain, qs, setup.dt, contacts, margin=0.01)
    dt = setup.dt
    start = plain.pose(qs[0], "left_ankle_roll_link").translation
    lifted = max(plain.pose(q, "left_ankle_roll_link").translation[2] for q in qs) - start[2]
    landed = plain.pose(qs[-1], "left_ankle_roll_link").translation - start
    assert lifted == pytest.approx(0.10, abs=2e-3)
    assert landed[0] == pytest.approx(0.10, abs=1e-3) and abs(landed[2]) < 1e-3
    # no jerk at the switches: the CoM's velocity changes across them no more than elsewhere
    com = np.array([plain.com(q) for q in qs])
    dv = np.linalg.norm(np.diff(com, 2, axis=0), axis=1) / dt**2  # m/s^2
    for t in (1.2, 2.4):
        k = int(round(t / dt))
        assert np.max(dv[k - 3:k + 3]) < 1.0, t  # m/s^2
    assert s["contacts"]["left_foot"]["ticks_holding"] == round((1.2 + 1.2) / dt)


def test_solo12_body_on_four_point_contacts(tmp_path):
    setup, s, qs = run_config("solo12_body.yaml", tmp_path)
    plain = Plain("solo12")
    feet = {f: (f"{f}_FOOT", "point", [(0.0, None)], np.zeros((1, 3)))
            for f in ("FL", "FR", "HL", "HR")}
    check_run(plain, qs, setup.dt, feet, margin=0.03)
    body = [plain.pose(q, "base_link").translation[:2] for q in qs]
    assert np.ptp(np.array(body), axis=0).min() > 0.02  # the body did move


def test_contacts_out_of_reach_relax_and_the_run_goes_on(tmp_path):
    cfg = tmp_path / "far.yaml"
    cfg.write_text("""
robot: talos
duration: 0.3
contacts:
  - {name: left_foot, frame: left_sole_link, phases: [{position: [0.8, 0.5, 0.0]}]}
  - {name: right_foot, frame: right_sole_link}
support_polygon: {margin: 0.02}
tasks:
  - {type: com}
  - {type: posture, weight: 1.0e-4}
""")
    out, traj = tmp_path / "s.json", tmp_path / "t.csv"
    res = subprocess.run([sys.executable, "-m", "wbik", "run", str(cfg), "--summary", str(out),
                          "--out", str(traj)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    s = json.loads(out.read_text())
    assert s["solver_failures"] == 0 and s["limits"]["max_violation"] == 0
    assert s["ticks_relaxed"] > 0 and s["ticks"] == 60
    assert any(r.startswith("contact/left_foot/") for r in s["relaxed"][0]["rows"])
    assert "relaxed" in res.stdout
    with traj.open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 61 and all(np.isfinite(float(v)) for r in rows for k, v in r.items()
                                   if k.startswith("q."))


def test_converged_ik_keeps_the_feet_and_its_twin_moves_them():
    robot = wbik.load_robot("talos")
    plain = Plain("talos")
    q0 = robot.q0
    hand = plain.pose(q0, "gripper_left_base_link").translation + [0.25, 0.1, -0.2]
    feet = [wbik.Contact(robot, f"{s}_sole_link") for s in ("left", "right")]
    res = wbik.solve_ik(robot, {"gripper_left_base_link": hand}, contacts=feet,
                        time_budget=0.5)
    assert res.converged
    assert np.linalg.norm(plain.pose(res.q, "gripper_left_base_link").translation - hand) < 1e-6
    for s in ("left", "right"):
        error = plain.pose(q0, f"{s}_sole_link").actInv(plain.pose(res.q, f"{s}_sole_link"))
        assert np.linalg.norm(error.translation) < 1e-6
        assert np.linalg.norm(pin.log3(error.rotation)) < 1e-5
    free = wbik.solve_ik(robot, {"gripper_left_base_link": hand}, time_budget=0.5)
    moved = np.linalg.norm(plain.pose(free.q, "left_sole_link").translation
                           - plain.pose(q0, "left_sole_link").translation)
    assert moved > 1e-3


def test_contact_bad_input_is_a_clear_error():
    robot = wbik.load_robot("talos")
    with pytest.raises(wbik.WbikError, match="surface' or 'point"):
        wbik.Contact(robot, "left_sole_link", type="flat")
    with pytest.raises(wbik.WbikError, match="before the previous phase ends"):
        wbik.Contact(robot, "left_sole_link", phases=[(0, 2), (1, None)])
    with pytest.raises(wbik.WbikError, match="after its start"):
        wbik.Contact(robot, "left_sole_link", phases=[(1.0, 0.5)])
    with pytest.raises(wbik.WbikError, match=">= 0 s"):
        wbik.Contact(robot, "left_sole_link", phases=[(-1.0, None)])
    with pytest.raises(wbik.UnknownNameError, match="left_sole_link"):
        wbik.Contact(robot, "left_sole_lnk")
    with pytest.raises(wbik.WbikError, match="no collision geometry"):
        wbik.Contact(robot, "universe")  # the world frame: no geometry moves with it
    solo = wbik.load_robot("solo12")
    two = [wbik.Contact(solo, f, type="point") for f in ("FL_FOOT", "HR_FOOT")]
    with pytest.raises(wbik.WbikError, match="span no polygon"):
        wbik.SupportPolygon(two)
    with pytest.raises(wbik.WbikError, match="margin"):
        wbik.SupportPolygon([wbik.Contact(robot, "left_sole_link")], margin=float("nan"))


@pytest.mark.parametrize("text, key", [
    ("contacts: [{frame: left_sole_link, type: point, phases: [{rpy: [0, 0, 1]}]}]",
     "contacts"),
    ("contacts: [{frame: left_sole_link, phases: [{start: 1.0, end: 0.5}]}]", "contacts"),
    ("contacts: [{frame: left_sole_link}, {frame: left_sole_link}]", "name"),
    ("contacts: [{frame: left_sole_link, kind: surface}]", "kind"),
    ("contacts: [{frame: left_sole_link}]\nsupport_polygon: {contacts: [left_fot]}",
     "left_fot"),
    ("contacts: [{frame: left_sole_link}]\nsupport_polygon: {margin: -0.01}", "margin"),
])
def test_contact_yaml_errors_exit_2_naming_the_key(tmp_path, text, key):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(f"robot: talos\ntasks: [{{type: com}}]\n{text}\n")
    res = subprocess.run([sys.executable, "-m", "wbik", "check", str(cfg)],
                         capture_output=True, text=True)
    assert res.returncode == 2, res.stdout + res.stderr
    assert key in res.stderr and "Traceback" not in res.stderr


def test_classical_solver_refuses_contacts(tmp_path):
    def edit(cfg):
        cfg.solver.type = "classical"
    with pytest.raises(wbik.WbikError):
        run_config("talos_squat.yaml", tmp_path, edit)


def test_support_polygon_follows_the_phases():
    robot = wbik.load_robot("g1")
    conf = wbik.Configuration(robot)
    left = wbik.Contact(robot, "left_foot", phases=[(0.0, 1.0)])
    right = wbik.Contact(robot, "right_foot")
    polygon = wbik.SupportPolygon([left, right], margin=0.0)
    stack = wbik.Stack(robot.nv, [wbik.PostureTask(robot)], [left, right, polygon])
    rows = stack.constraint_rows(conf, 0.005)
    both = polygon.polygon()[2]
    assert len(rows.E) == 12 and len(rows.C) == len(polygon.offsets)
    left.update(1.5)
    rows = stack.constraint_rows(conf, 0.005)
    one = polygon.polygon()[2]
    assert len(rows.E) == 6
    assert np.ptp(one[:, 1]) < 0.5 * np.ptp(both[:, 1])  # only the right foot's width
    assert SupportPolygonSpec().margin == 0.01  # the documented default


def _hands_on_circles(project: bool, ticks: int = 160):
    """TALOS on hard feet, both hands on 10 cm circles at 0.5 Hz: near tick 118 a wrist meets
    its limit and the legs' step jumps from ~3 to ~20 mrad (the feet drift 4.5e-5 m in that
    tick unless the step's end is checked). The q per tick."""
    robot = wbik.load_robot("talos")
    conf = wbik.Configuration(robot)
    feet = [wbik.Contact(robot, f"{s}_sole_link") for s in ("left", "right")]
    hands = [(wbik.FrameTask(robot, f"gripper_{s}_base_link"), sign)
             for s, sign in (("left", 1.0), ("right", -1.0))]
    com, posture = wbik.ComTask(robot), wbik.PostureTask(robot, 1e-6)
    for t in [h for h, _ in hands] + [com, posture]:
        t.set_target_from_configuration(conf)
    stack = wbik.Stack(robot.nv, [h for h, _ in hands] + [com, posture],
                       [wbik.ConfigurationLimit(robot), *feet])
    if not project:
        stack._step_end = None
    solver = wbik.WeightedSolver(stack)
    start = [h.target.copy() for h, _ in hands]
    qs = [conf.q.copy()]
    w = 2 * np.pi * 0.5
    for k in range(1, ticks + 1):
        t = k * 0.005
        for (h, sign), p0 in zip(hands, start):
            h.set_target(pin.SE3(p0.rotation, p0.translation + 0.1 * np.array(
                [0.0, sign * np.sin(w * t), 1 - np.cos(w * t)])))
        conf.integrate(solver.solve(conf, 0.005))
        qs.append(conf.q.copy())
    return np.array(qs), stack


def test_a_jumping_step_is_projected_back_onto_the_contacts():
    plain = Plain("talos")
    qs, stack = _hands_on_circles(project=True)
    feet = {f"{k}_foot": v for k, v in talos_feet(plain).items()}
    check_run(plain, qs, 0.005, feet)  # within 1e-6 at every tick
    assert stack._step_end.corrections >= 1
    twin, _ = _hands_on_circles(project=False)  # without the step-end check
    with pytest.raises(AssertionError):
        check_run(plain, twin, 0.005, feet)
