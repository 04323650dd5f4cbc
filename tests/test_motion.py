"""Motion generation: profiles, task- and joint-space interpolation, waypoints, tracking of
moving targets with feed-forward, online jerk-limited goals, and retiming."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbik
from wbik.config import load_setup
from wbik.loop import run_setup
from wbik.motion import PROFILES, Curve, PoseSpace, Segment, Waypoints, profile
from wbik.resources import data_dir

CONFIGS = data_dir("configs")


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_profiles_start_at_0_end_at_1_and_never_go_back(name):
    mp = profile(name)
    s = np.linspace(0, 1, 2001)
    values = np.array([mp(x)[0] for x in s])
    rates = np.array([mp(x)[1] for x in s])
    assert abs(mp(0.0)[0]) < 1e-15 and abs(mp(1.0)[0] - 1.0) < 1e-12
    assert np.all(np.diff(values) >= -1e-15) and np.all(rates >= -1e-12)
    # the derivative is the derivative
    assert np.allclose(np.gradient(values, s)[5:-5], rates[5:-5], atol=2e-3)
    if name != "ramp":
        assert rates[0] < 1e-9 and rates[-1] < 1e-9  # starts and stops at rest
    if name == "sine":
        assert np.isclose(mp(0.3)[0], 0.5 * (1 - np.cos(np.pi * 0.3)))


def test_pose_segment_is_straight_and_takes_the_shortest_rotation():
    a = pin.SE3(pin.exp3(np.array([0.1, 0.2, 0.3])), np.array([0.1, 0.0, 0.5]))
    b = pin.SE3(pin.exp3(np.array([-0.4, 0.2, 1.0])), np.array([0.4, -0.2, 0.7]))
    seg = Segment(PoseSpace(), a, b, 2.0, "minimum_jerk")
    assert seg.sample(0.0)[0].isApprox(a) and seg.sample(2.0)[0].isApprox(b)
    angle = np.linalg.norm(pin.log3(a.rotation.T @ b.rotation))
    for t in np.linspace(0, 2, 21):
        pose, _ = seg.sample(t)
        d = pose.translation - a.translation
        assert np.linalg.norm(np.cross(d, b.translation - a.translation)) < 1e-12  # on the line
        from_a = np.linalg.norm(pin.log3(a.rotation.T @ pose.rotation))
        to_b = np.linalg.norm(pin.log3(pose.rotation.T @ b.rotation))
        assert abs(from_a + to_b - angle) < 1e-9  # on the geodesic
    # velocity = derivative of the path
    (p1, _), (p2, v) = seg.sample(0.999), seg.sample(1.0)
    assert np.allclose((p2.translation - p1.translation) / 1e-3, v[:3], atol=1e-3)


def test_task_space_interpolation_keeps_the_hand_on_the_straight_line(tmp_path):
    path = tmp_path / "line.yaml"
    path.write_text("""
robot: panda
duration: 2.5
tasks:
  - type: frame
    frame: panda_hand
    gain: 0.3
    target: {relative: true, position: [0.15, 0.20, -0.15]}
    motion: {type: interpolate, duration: 2.0}
  - {type: posture, weight: 1.0e-6}
""")
    setup = load_setup(path)
    hand = setup.tasks[0]
    start = setup.configuration.frame_pose(hand.frame_id).translation.copy()
    goal = start + np.array([0.15, 0.20, -0.15])
    conf, fid = setup.configuration, hand.frame_id
    record = run_setup(setup)
    direction = (goal - start) / np.linalg.norm(goal - start)
    worst = 0.0
    for q in record.q:
        conf.update(q)
        d = conf.frame_pose(fid).translation - start
        worst = max(worst, np.linalg.norm(d - (d @ direction) * direction))
    assert worst < 1e-3
    assert np.linalg.norm(conf.frame_pose(fid).translation - goal) < 1e-4


def test_circle_tracking_error_stays_below_bound():
    """panda_circle.yaml: 10 cm radius, 0.31 m/s; with feed-forward the hand stays within
    0.2 mm of the moving target once the 0.5 s ramp is over (measured: ~0.05 mm)."""
    setup = load_setup(CONFIGS / "panda_circle.yaml")
    record = run_setup(setup)
    errors = np.array(record.errors["hand"]["position_error"])
    times = np.array(record.times)
    assert np.max(errors[times > 0.5]) < 2e-4
    # and without feed-forward the same gain lags far behind: the feed-forward does the work
    setup = load_setup(CONFIGS / "panda_circle.yaml")
    setup.motions[0].use_feedforward = False
    lagging = np.array(run_setup(setup).errors["hand"]["position_error"])
    assert np.max(lagging[times > 0.5]) > 10 * np.max(errors[times > 0.5])


def test_waypoints_pass_through_their_points_and_cycle():
    space = wbik.motion.VectorSpace()
    path = Waypoints(space, np.zeros(3), [(np.array([1.0, 0, 0]), 1.0, "sine"),
                                          (np.array([1.0, 1, 0]), 2.0, "ramp")], cyclic=True)
    assert np.allclose(path.sample(1.0)[0], [1, 0, 0])
    assert np.allclose(path.sample(3.0)[0], [1, 1, 0])
    assert np.allclose(path.sample(4.0)[0], 0.0) and np.allclose(path.sample(5.0)[0], [1, 0, 0])
    c = Curve("circle", np.zeros(3), 0.1, 2.0, ramp=0.0)  # through the start, half a lap
    assert np.allclose(c.sample(0.0)[0], 0) and np.allclose(c.sample(1.0)[0], -0.2 * c.u)
    assert abs(c.u @ [0, 0, 1]) < 1e-15 and abs(c.v @ [0, 0, 1]) < 1e-15  # horizontal plane


def test_ur5_waypoints_config_visits_its_waypoints():
    setup = load_setup(CONFIGS / "ur5_waypoints.yaml")
    tool = setup.tasks[0]
    start = setup.configuration.frame_pose(tool.frame_id).translation.copy()
    record = run_setup(setup)
    conf = wbik.Configuration(setup.robot)
    for t, offset in ((1.0, [0.10, 0.0, 0.0]), (2.0, [0.10, 0.15, 0.05]), (3.0, [0.0, 0.15, 0.10])):
        conf.update(record.q[int(round(t / setup.dt))])
        assert np.linalg.norm(conf.frame_pose(tool.frame_id).translation - start - offset) < 5e-4


def test_online_goals_are_followed_within_limits():
    setup = load_setup(CONFIGS / "panda_online.yaml")
    hand, motion = setup.tasks[0], setup.motions[0]
    start = setup.configuration.frame_pose(hand.frame_id).copy()
    targets = []
    original = motion.update

    def spy(t):
        original(t)
        targets.append(hand.target.translation.copy())

    motion.update = spy
    record = run_setup(setup)
    p = np.array(targets)
    v = np.diff(p, axis=0) / setup.dt
    a = np.diff(v, axis=0) / setup.dt
    assert np.max(np.abs(v)) <= 0.25 + 1e-6 and np.max(np.abs(a)) <= 1.0 + 1e-3
    assert np.linalg.norm(p[int(1.2 / setup.dt) - 2] - start.translation - [0.1, 0, 0]) < 1e-3
    conf = wbik.Configuration(setup.robot, record.q[-1])
    final = conf.frame_pose(hand.frame_id)
    assert np.linalg.norm(final.translation - start.translation) < 1e-4
    assert abs(np.linalg.norm(pin.log3(start.rotation.T @ final.rotation)) - 0.5) < 1e-3


def test_joint_interpolation_is_a_straight_joint_path_to_the_ik_solution():
    setup = load_setup(CONFIGS / "panda_joint_interpolation.yaml")
    q0 = setup.configuration.q.copy()
    record = run_setup(setup)
    qs = np.array(record.q)
    qT = qs[-1]
    d = (qT - q0) / np.linalg.norm(qT - q0)
    off_line = [np.linalg.norm((q - q0) - ((q - q0) @ d) * d) for q in qs]
    assert max(off_line) < 1e-6
    hand = record.errors["hand"]
    assert hand["position_error"][-1] < 1e-5 and hand["orientation_error"][-1] < 1e-4


def test_retimed_output_respects_velocity_and_acceleration_limits(tmp_path):
    import json
    import subprocess
    import sys

    out, summary = tmp_path / "t.npz", tmp_path / "s.json"
    subprocess.run([sys.executable, "-m", "wbik", "run", str(CONFIGS / "panda_reach.yaml"),
                    "--out", str(out), "--retime", "--max-acceleration", "3",
                    "--summary", str(summary), "-q"], check=True)
    data = np.load(out)
    t = data["time"]
    q = np.stack([data[k] for k in data.files if k.startswith("q.")], axis=1)
    robot = wbik.load_robot("panda")
    v = np.diff(q, axis=0) / np.diff(t)[:, None]
    assert np.all(np.abs(v) <= robot.velocity_limit * 1.02)
    a = np.diff(v, axis=0) / np.diff(t)[1:, None]
    assert np.max(np.abs(a)) <= 3.0 * 1.1
    s = json.loads(summary.read_text())
    assert s["retimed"]["acceleration_limit"] == 3.0 and s["retimed"]["duration"] > 0
    assert s["retimed"]["velocity_limits"]["panda_joint1"] == pytest.approx(2.175)
