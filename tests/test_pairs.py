"""Self-collision pairs on real robots: adjacency, the SRDF's disabled pairs, default
collisions at the default posture, include/exclude patterns, and the robot's SRDF and filters."""

from __future__ import annotations

import subprocess
import sys
import time
import warnings

import coal
import numpy as np
import pinocchio as pin
import pytest

import wbik
import wbik.robot
from wbik.collision import (DefaultCollisionWarning, PairSet, collision_geometry,
                            select_pairs, srdf_disabled_pairs)


def quiet_select(robot, geometry=None, **kw) -> PairSet:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DefaultCollisionWarning)
        return select_pairs(robot, geometry or collision_geometry(robot), **kw)


def by_name(s: PairSet) -> dict[frozenset, str]:
    """Every pair by its geometry names: its reason, or "enabled"."""
    out = {frozenset((s.names[i], s.names[j])): r for (i, j), r in s.disabled.items()}
    out.update({frozenset((s.names[i], s.names[j])): "enabled" for i, j in s.enabled})
    return out


def loader_pairs(name: str) -> set[frozenset]:
    """The pairs example-robot-data's loader keeps (all but the SRDF's), by geometry name."""
    from example_robot_data.robots_loader import loader

    g = loader(name).robot.collision_model
    return {frozenset((g.geometryObjects[p.first].name, g.geometryObjects[p.second].name))
            for p in g.collisionPairs}


def fresh_hulls(robot) -> pin.GeometryModel:
    """The robot's collision geometry with meshes as hulls, built here, independently."""
    g = pin.GeometryModel()
    for obj in robot.collision_model.geometryObjects:
        shape = obj.geometry.clone()
        if isinstance(shape, coal.BVHModelBase):
            shape.buildConvexHull(True, "Qt")
            shape = shape.convex
        g.addGeometryObject(pin.GeometryObject(obj.name, obj.parentJoint, obj.parentFrame,
                                               obj.placement, shape))
    return g


# ---- geometry ---------------------------------------------------------------------------------
def test_collision_geometry_is_a_copy_with_hulls_and_no_pairs(robots):
    talos = robots("talos")
    pairs_before = len(talos.collision_model.collisionPairs)
    g = collision_geometry(talos)
    assert g.ngeoms == talos.collision_model.ngeoms == 52 and len(g.collisionPairs) == 0
    kinds = {type(o.geometry).__name__ for o in g.geometryObjects}
    assert "Convex" in kinds and {"Box", "Cylinder"} <= kinds  # primitives stay
    assert not any(isinstance(o.geometry, coal.BVHModelBase) for o in g.geometryObjects)
    # the robot's own geometry is untouched
    assert len(talos.collision_model.collisionPairs) == pairs_before
    assert isinstance(talos.collision_model.geometryObjects[0].geometry, coal.BVHModelBase)
    exact = collision_geometry(talos, exact_meshes=True)
    assert isinstance(exact.geometryObjects[0].geometry, coal.BVHModelBase)
    assert len(exact.collisionPairs) == 0


def test_robot_without_collision_geometry_is_a_clear_error(robots):
    with pytest.raises(wbik.WbikError, match="no collision geometry"):
        collision_geometry(robots("planar3"))


# ---- adjacency --------------------------------------------------------------------------------
def test_a_robot_cut_down_by_its_loader_has_its_own_collision_geometry():
    """example-robot-data's talos_legs keeps the legs' joints only, but its loader leaves the
    whole TALOS's collision model (geometries on joints the model lacks): wbik keeps the
    geometries of its own joints, and the scene, its pairs and their distances work."""
    robot = wbik.load_robot("talos_legs")
    model, geometry = robot.model, robot.collision_model
    assert geometry.ngeoms == len(robot.visual_model.geometryObjects) == 13
    assert all(g.parentJoint < model.njoints and g.parentFrame < model.nframes
               and model.frames[g.parentFrame].parentJoint == g.parentJoint
               for g in geometry.geometryObjects)
    scene = wbik.CollisionScene(robot)
    assert len(scene.pairs) > 20
    d = scene.all_distances(wbik.Configuration(robot))
    assert np.all(np.isfinite(d)) and np.all(d > scene.safety_distance)


def test_adjacent_pairs_are_parent_child_and_same_joint(robots):
    s = by_name(quiet_select(robots("talos")))
    assert len(s) == 52 * 51 // 2
    pair = lambda a, b: frozenset((a, b))  # noqa: E731
    assert s[pair("arm_left_3_link_0", "arm_left_4_link_0")] == "adjacent"
    assert s[pair("torso_2_link_0", "arm_left_1_link_0")] == "adjacent"
    assert s[pair("base_link_0", "leg_right_1_link_0")] == "adjacent"
    # welded by fixed joints: the wrist, gripper base and fingers are all on arm_left_7_joint
    assert s[pair("arm_left_7_link_0", "gripper_left_fingertip_3_link_0")] == "adjacent"
    assert s[pair("wrist_left_ft_link_0", "gripper_left_base_link_0")] == "adjacent"
    # two joints apart: not adjacent
    assert s[pair("arm_left_3_link_0", "arm_left_5_link_0")] != "adjacent"
    assert s[pair("leg_left_1_link_0", "leg_left_3_link_0")] != "adjacent"
    assert s[pair("arm_left_1_link_0", "arm_right_1_link_0")] != "adjacent"  # siblings
    ur5 = by_name(quiet_select(robots("ur5")))
    assert ur5[pair("base_link_0", "shoulder_link_0")] == "adjacent"  # joint 1 on the universe
    assert ur5[pair("base_link_0", "upper_arm_link_0")] != "adjacent"


def test_locked_joints_fuse_links_into_adjacent_pairs(robots):
    panda = robots("panda")  # fingers locked: they now hang on panda_joint7
    joint7 = panda.model.getJointId("panda_joint7")
    fingers = [o for o in panda.collision_model.geometryObjects if "finger" in o.name]
    assert fingers and all(o.parentJoint == joint7 for o in fingers)
    assert all(panda.model.frames[o.parentFrame].name in ("panda_leftfinger",
                                                          "panda_rightfinger")
               for o in fingers)
    s = by_name(quiet_select(panda))
    assert s[frozenset(("panda_leftfinger_0", "panda_rightfinger_0"))] == "adjacent"
    assert s[frozenset(("panda_hand_0", "panda_leftfinger_2"))] == "adjacent"
    # unlocked, the fingers are on their own joints: the hand and a finger are still parent
    # and child, the two fingers are siblings
    free = wbik.load_robot("panda", locked_joints=[])
    t = by_name(quiet_select(free))
    assert t[frozenset(("panda_hand_0", "panda_leftfinger_0"))] == "adjacent"
    assert t[frozenset(("panda_leftfinger_0", "panda_rightfinger_0"))] != "adjacent"


# ---- the SRDF ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["panda", "talos", "ur5", "solo12"])
def test_enabled_pairs_are_among_the_srdf_pairs(robots, name):
    robot = robots(name)
    assert robot.srdf is not None and robot.srdf.endswith(".srdf")
    kept = loader_pairs(name)
    s = quiet_select(robot)
    enabled = {frozenset((s.names[i], s.names[j])) for i, j in s.enabled}
    assert enabled and enabled <= kept
    for (i, j), reason in s.disabled.items():
        if reason == "srdf":  # pairs the loader removed from its all-pairs set
            assert frozenset((s.names[i], s.names[j])) not in kept


def test_srdf_reason_and_include_reenables(robots):
    talos = robots("talos")
    g = collision_geometry(talos)
    from_srdf = srdf_disabled_pairs(talos, g)
    s = quiet_select(talos, g)
    assert {p for p, r in s.disabled.items() if r == "srdf"} <= from_srdf
    assert sum(r == "srdf" for r in s.disabled.values()) > 200
    # an SRDF pair named in include comes back; everything else stays as it was
    i, j = next(p for p, r in sorted(s.disabled.items()) if r == "srdf")
    link_a, link_b = s.link_pair(i, j)
    t = quiet_select(talos, g, include=[(link_b, link_a)])  # either order
    assert (i, j) in t.enabled and (i, j) not in t.disabled
    assert set(t.enabled) - {(i, j)} == set(s.enabled)
    kept = loader_pairs("talos")
    names = {frozenset((t.names[a], t.names[b])) for a, b in t.enabled}
    assert names <= kept | {frozenset((t.names[i], t.names[j]))}


def test_robot_without_srdf_disables_only_adjacent_and_default(robots):
    from example_robot_data.robots_loader import loader

    ur5 = loader("ur5")
    plain = wbik.load_robot({"urdf": ur5.df_path, "package_dirs": [ur5.model_path + "/../.."]})
    assert plain.srdf is None and len(plain.collision_model.collisionPairs) == 0
    s = quiet_select(plain)
    assert set(s.disabled.values()) <= {"adjacent", "default"} and len(s.enabled) == 20
    with_srdf = wbik.load_robot({"urdf": ur5.df_path, "srdf": ur5.srdf_path,
                                 "package_dirs": [ur5.model_path + "/../.."]})
    assert with_srdf.srdf == str(__import__("pathlib").Path(ur5.srdf_path).resolve())
    assert len(quiet_select(with_srdf).enabled) == 16
    assert robots("g1").srdf is None  # example-robot-data ships no SRDF for g1


# ---- default collisions -----------------------------------------------------------------------
@pytest.mark.parametrize("name, safety", [("solo12", 0.0), ("solo12", 0.02), ("talos", 0.0),
                                          ("talos", 0.03), ("panda", 0.01), ("ur5", 0.05)])
def test_enabled_pairs_are_clear_at_the_default_posture(robots, name, safety):
    robot = robots(name)
    s = quiet_select(robot, safety_distance=safety)
    g = fresh_hulls(robot)  # checked independently: plain computeDistance, pair by pair
    for i, j in s.enabled + [p for p, r in s.disabled.items() if r == "default"]:
        g.addCollisionPair(pin.CollisionPair(i, j))
    data, gdata = robot.model.createData(), g.createData()
    pin.updateGeometryPlacements(robot.model, data, g, gdata, robot.q0)
    d = np.array([pin.computeDistance(g, gdata, k).min_distance
                  for k in range(len(g.collisionPairs))])
    enabled, default = d[:len(s.enabled)], d[len(s.enabled):]
    assert np.all(enabled >= safety)
    assert np.all(default < safety)
    assert np.allclose(enabled, [s.distances[p] for p in s.enabled], atol=1e-6)


def test_default_collisions_are_found_and_warned_once(robots):
    solo = robots("solo12")
    with pytest.warns(DefaultCollisionWarning) as caught:
        s = select_pairs(solo, collision_geometry(solo))
    assert len(caught) == 1
    default = sorted(s.pair_name(*p) for p, r in s.disabled.items() if r == "default")
    # the base's hull overlaps each upper leg at the standing posture
    assert default == sorted(f"base_link_0/{leg}_UPPER_LEG_0" for leg in ("FL", "FR", "HL", "HR"))
    message = str(caught[0].message)
    assert "4 self-collision pairs" in message and "include" in message
    assert "base_link_0/" in message
    # include keeps one of them (and the warning counts the rest)
    with pytest.warns(DefaultCollisionWarning, match="3 self-collision pairs"):
        t = select_pairs(solo, collision_geometry(solo), include=[("base_link", "FL_UPPER_LEG")])
    i, j = s.names.index("base_link_0"), s.names.index("FL_UPPER_LEG_0")
    assert (i, j) in t.enabled and t.distances[(i, j)] < 0
    # another posture: the distances are taken there
    q = solo.random_configuration(np.random.default_rng(3))
    u = quiet_select(solo, q=q)
    g = fresh_hulls(solo)
    data, gdata = solo.model.createData(), None
    for a, b in u.distances:
        g.addCollisionPair(pin.CollisionPair(a, b))
    gdata = g.createData()
    pin.updateGeometryPlacements(solo.model, data, g, gdata, q)
    d = [pin.computeDistance(g, gdata, k).min_distance for k in range(len(g.collisionPairs))]
    assert np.allclose(d, list(u.distances.values()), atol=1e-6)
    assert not np.allclose(d, [s.distances.get(p, np.nan) for p in u.distances], atol=1e-3)


def test_no_warning_without_default_collision(robots):
    with warnings.catch_warnings():
        warnings.simplefilter("error", DefaultCollisionWarning)
        select_pairs(robots("ur5"), collision_geometry(robots("ur5")))


# ---- include / exclude ------------------------------------------------------------------------
def test_exclude_by_link_name_and_glob(robots):
    talos = robots("talos")
    g = collision_geometry(talos)
    base = quiet_select(talos, g)
    s = quiet_select(talos, g, exclude=[("arm_left_*", "arm_right_*"), ("head_2_link", "*")])
    for (i, j), reason in s.disabled.items():
        if reason == "excluded":
            a, b = s.link_pair(i, j)
            assert {a[:9], b[:9]} == {"arm_left_", "arm_right"} or "head_2_link" in (a, b)
    left = [k for k, n in enumerate(s.links) if n.startswith("arm_left_")]
    right = [k for k, n in enumerate(s.links) if n.startswith("arm_right_")]
    between = {(min(a, b), max(a, b)) for a in left for b in right}
    assert between and not between & set(s.enabled)
    head = s.links.index("head_2_link")
    assert not any(head in p for p in s.enabled)
    assert s.counts()["excluded"] > 0 and len(s.enabled) < len(base.enabled)
    assert set(s.enabled) <= set(base.enabled)  # exclude never adds
    # a geometry name works as well as a link name
    i, j = base.enabled[0]
    t = quiet_select(talos, g, exclude=[(base.names[j], base.names[i])])
    assert t.disabled == {**base.disabled, (i, j): "excluded"}


def test_exclude_and_include_patterns_match_in_either_order(robots):
    talos = robots("talos")
    g = collision_geometry(talos)
    a, b = g.getGeometryId("arm_left_7_link_0"), g.getGeometryId("leg_left_4_link_0")
    p = (min(a, b), max(a, b))
    base = quiet_select(talos, g)
    assert p in base.enabled
    for pattern in [("arm_left_7_link", "leg_left_4_link"), ("leg_left_4_link", "arm_left_7_link"),
                    ("leg_left_4*", "arm_left_[7]_link_0")]:
        s = quiet_select(talos, g, exclude=[pattern])
        assert s.disabled[p] == "excluded" and len(s.enabled) == len(base.enabled) - 1
    # include beats exclude, and brings back adjacent pairs too (the user asked for them)
    c = g.getGeometryId("arm_left_6_link_0")
    s = quiet_select(talos, g, exclude=[("arm_left_7_link", "*")],
                     include=[("arm_left_7_link", "leg_left_4_link"),
                              ("arm_left_6_link", "arm_left_7_link")])
    assert p in s.enabled and (min(a, c), max(a, c)) in s.enabled
    assert base.disabled[(min(a, c), max(a, c))] == "adjacent"


def test_unknown_names_raise_with_a_near_match(robots):
    talos = robots("talos")
    g = collision_geometry(talos)
    with pytest.raises(wbik.UnknownNameError, match="arm_left_3_link") as info:
        select_pairs(talos, g, exclude=[("arm_left_3_lnk", "*")])
    assert "arm_left_3_lnk" in str(info.value)
    with pytest.raises(wbik.UnknownNameError, match="gripper_left_base_link"):
        select_pairs(talos, g, include=[("torso_2_link", "gripper_left_bse_link*")])
    with pytest.raises(wbik.WbikError, match="pair of two"):
        select_pairs(talos, g, exclude=[("torso_2_link",)])
    with pytest.raises(wbik.WbikError, match="pair of two"):
        select_pairs(talos, g, include=[("torso_2_link", 3)])
    with pytest.raises(wbik.WbikError, match="list of"):
        select_pairs(talos, g, include="torso_2_link")


# ---- robot-level filters and SRDF -------------------------------------------------------------
def test_load_robot_filters_are_merged_with_the_call(robots):
    talos = wbik.load_robot("talos", collision_exclude=[["head_*", "*"]],
                            collision_include=[("arm_left_3_link", "arm_left_4_link")])
    assert talos.collision_exclude == (("head_*", "*"),)
    assert talos.collision_include == (("arm_left_3_link", "arm_left_4_link"),)
    g = collision_geometry(talos)
    s = quiet_select(talos, g, exclude=[("leg_left_4_link", "arm_left_7_link")])
    heads = {k for k, n in enumerate(s.links) if n.startswith("head_")}
    assert not any(set(p) & heads for p in s.enabled)
    a, b = g.getGeometryId("arm_left_3_link_0"), g.getGeometryId("arm_left_4_link_0")
    assert (a, b) in s.enabled  # an adjacent pair the robot asks to keep
    c, d = sorted((g.getGeometryId("leg_left_4_link_0"), g.getGeometryId("arm_left_7_link_0")))
    assert s.disabled[(c, d)] == "excluded"
    with pytest.raises(wbik.UnknownNameError, match="head_1_link"):
        wbik.load_robot("talos", collision_include=[["torso_2_link", "hed_1_link"]])
    with pytest.raises(wbik.WbikError, match=r"collision_exclude\[0\].*pair of two"):
        wbik.load_robot("ur5", collision_exclude=[["base_link", "tool0", "x"]])


def test_registry_collisions_block(tmp_path, monkeypatch):
    (tmp_path / "arm.yaml").write_text(
        "source: {example_robot_data: ur5}\n"
        "collisions:\n  include: [[base_link, shoulder_link]]\n"
        "  exclude: [[forearm_link, 'wrist_*']]\n")
    (tmp_path / "bad.yaml").write_text(
        "source: {example_robot_data: ur5}\ncollisions: {exclude: [forearm_link]}\n")
    (tmp_path / "typo.yaml").write_text(
        "source: {example_robot_data: ur5}\ncollisions: {exlude: []}\n")
    monkeypatch.setattr(wbik.robot, "data_dir", lambda sub: tmp_path)
    arm = wbik.load_robot("arm")
    assert arm.collision_include == (("base_link", "shoulder_link"),)
    assert arm.collision_exclude == (("forearm_link", "wrist_*"),)
    assert arm.srdf is not None
    s = quiet_select(arm)
    names = by_name(s)
    assert names[frozenset(("base_link_0", "shoulder_link_0"))] == "enabled"
    assert names[frozenset(("forearm_link_0", "wrist_3_link_0"))] in ("excluded", "srdf",
                                                                      "adjacent")
    assert names[frozenset(("forearm_link_0", "ee_link_0"))] == "enabled"
    # a keyword replaces the registry's value
    other = wbik.load_robot("arm", collision_include=[])
    assert other.collision_include == () and other.collision_exclude == arm.collision_exclude
    with pytest.raises(wbik.WbikError, match=r"robots/bad.yaml: collisions.exclude\[0\]"):
        wbik.load_robot("bad")
    with pytest.raises(wbik.WbikError, match="include and exclude"):
        wbik.load_robot("typo")


# ---- speed and the command line ---------------------------------------------------------------
def test_talos_selects_fast(robots):
    talos = robots("talos")
    g = collision_geometry(talos)
    quiet_select(talos, g)  # warm
    start = time.perf_counter()
    s = quiet_select(talos, g)
    assert time.perf_counter() - start < 0.5
    assert len(s.enabled) + len(s.disabled) == 1326


def wbik_cli(*args):
    return subprocess.run([sys.executable, "-m", "wbik", *args], capture_output=True, text=True,
                          timeout=300)


def test_frames_collisions_command():
    res = wbik_cli("frames", "ur5", "--collisions")
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert "self-collision pairs checked: 16 of 28" in out
    assert "upper_arm_link_0/wrist_1_link_0" in out and "upper_arm_link/wrist_1_link" in out
    assert "disabled: adjacent 8, srdf 4, excluded 0, default 0 (total 12)" in out
    assert "shoulder_pan_joint" not in out  # the joint listing is left out
    res = wbik_cli("frames", "solo12", "--collisions", "--safety-distance", "0.01")
    assert res.returncode == 0 and "default 4" in res.stdout and "note:" in res.stdout
    res = wbik_cli("frames", "ur5")  # unchanged without the flag
    assert res.returncode == 0 and "shoulder_pan_joint" in res.stdout
    assert "self-collision" not in res.stdout
    res = wbik_cli("frames", "ur5", "--safety-distance", "0.01")
    assert res.returncode == 2 and "--collisions" in res.stderr
    res = wbik_cli("frames", "planar3", "--collisions")
    assert res.returncode == 2 and "no collision geometry" in res.stderr
    assert "Traceback" not in res.stderr
