"""Loading robots: registry, example-robot-data, URDF paths; names checked with near matches."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbik
from wbik.resources import data_dir


@pytest.mark.parametrize("name, nv, floating", [("ur5", 6, False), ("panda", 7, False),
                                                ("talos", 38, True), ("g1", 35, True),
                                                ("solo12", 18, True), ("tiago", 10, False),
                                                ("planar3", 3, False), ("kinova", 6, False)])
def test_registry_entries_load_with_their_frames_and_postures(robots, name, nv, floating):
    robot = robots(name)
    assert robot.nv == nv and robot.floating_base == floating
    assert robot.frames and all(robot.frame_id(role) >= 0 for role in robot.frames)
    assert robot.default_posture in robot.postures
    assert robot.limit_violation(robot.q0) == 0.0  # default postures respect the limits


def test_floating_base_has_no_position_limits(robots):
    talos = robots("talos")
    assert talos.q0[2] > 1.0  # half sitting at z = 1.019, outside erd's +-1 "limits"
    assert not set(talos.limited_v) & set(range(6))
    assert np.all(np.isinf(talos.velocity_limit[:6]))


def test_example_robot_data_name_not_in_registry():
    robot = wbik.load_robot("ur10")
    assert robot.nv == 6 and robot.model.existFrame("tool0")


def test_urdf_path_with_floating_base_and_locked_joints():
    urdf = data_dir("robots") / "planar3.urdf"
    fixed = wbik.load_robot(str(urdf))
    assert (fixed.nq, fixed.nv) == (3, 3)
    floating = wbik.load_robot({"urdf": str(urdf), "floating_base": True})
    assert (floating.nq, floating.nv) == (10, 9) and floating.floating_base
    locked = wbik.load_robot(str(urdf), locked_joints=["joint2"])
    assert locked.joint_names == ["joint1", "joint3"]


def test_urdf_with_package_dirs_and_srdf():
    from example_robot_data.robots_loader import loader

    panda = loader("panda")
    robot = wbik.load_robot({"urdf": panda.df_path, "srdf": panda.srdf_path,
                             "package_dirs": [str(panda.model_path) + "/../.."]})
    assert robot.nv == 9
    assert "default" in robot.postures  # the SRDF's reference posture
    assert robot.visual_model.ngeoms > 0
    assert 0 < len(robot.collision_model.collisionPairs) < robot.collision_model.ngeoms ** 2


def test_locked_joints_by_glob(robots):
    tiago = robots("tiago")
    assert not any(j.startswith(("hand_", "wheel_")) for j in tiago.joint_names)


@pytest.mark.parametrize("call, near", [
    (lambda: wbik.load_robot("pandda"), "panda"),
    (lambda: wbik.load_robot("panda").frame_id("panda_hnd"), "panda_hand"),
    (lambda: wbik.load_robot("panda").joint_id("panda_joint9"), "panda_joint7"),
    (lambda: wbik.load_robot("panda").posture("redy"), "ready"),
    (lambda: wbik.load_robot("ur5", locked_joints=["elbow"]), "elbow_joint"),
])
def test_unknown_names_list_near_matches(call, near):
    with pytest.raises(wbik.UnknownNameError) as info:
        call()
    assert near in str(info.value)


def test_integrate_keeps_quaternion_unit(robots):
    talos = robots("talos")
    conf = wbik.Configuration(talos)
    rng = np.random.default_rng(1)
    for _ in range(50):
        conf.integrate(rng.normal(size=talos.nv), 0.05)
    assert abs(np.linalg.norm(conf.q[3:7]) - 1) < 1e-12
    expected = pin.integrate(talos.model, talos.q0, np.zeros(talos.nv))
    assert np.allclose(wbik.Configuration(talos).q, expected)


def test_configuration_rejects_bad_q(robots):
    with pytest.raises(wbik.WbikError, match="nq"):
        wbik.Configuration(robots("ur5"), np.zeros(5))
    with pytest.raises(wbik.WbikError, match="NaN"):
        wbik.Configuration(robots("ur5"), np.full(6, np.nan))
