"""SRDF generation by sampling (wbik srdf): the shipped SRDFs' adjacent pairs are found, the
file reads back in Pinocchio and removes exactly its link pairs, the reasons agree with the
sample counts, and the result does not depend on the number of jobs."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

import wbik
from wbik.collision import collision_geometry, generate_srdf
from wbik.collision.pairs import geometry_links
from wbik.collision.srdf import ALWAYS_FRACTION, _Layout, _Sampler

SAMPLES = 300


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """panda with two worker processes, talos in this process (both seeds fixed)."""
    folder = tmp_path_factory.mktemp("srdf")
    out = {}
    for name, jobs in (("panda", 2), ("talos", 1)):
        path = folder / f"{name}.srdf"
        out[name] = (generate_srdf(name, SAMPLES, out=path, seed=1, jobs=jobs), path)
    return out


def link_pairs(path) -> dict[frozenset, str]:
    root = ET.parse(path).getroot()
    return {frozenset((e.get("link1"), e.get("link2"))): e.get("reason")
            for e in root.iter("disable_collisions")}


@pytest.mark.parametrize("name", ["panda", "talos"])
def test_shipped_adjacent_pairs_are_disabled_too(robots, generated, name):
    robot = robots(name)
    report, path = generated[name]
    ours = link_pairs(path)
    with_geometry = set(geometry_links(robot, robot.collision_model))
    shipped = link_pairs(robot.srdf)
    adjacent = {p for p, r in shipped.items() if r == "Adjacent" and p <= with_geometry}
    assert len(adjacent) >= (10 if name == "panda" else 45)
    missing = sorted(tuple(sorted(p)) for p in adjacent if p not in ours)
    assert not missing
    # and we call them adjacent (the same joint or a parent and child joint)
    assert {ours[p] for p in adjacent} == {"Adjacent"}


@pytest.mark.parametrize("name", ["panda", "talos"])
def test_file_reads_back_in_pinocchio_and_removes_exactly_its_pairs(robots, generated, name):
    robot = robots(name)
    report, path = generated[name]
    root = ET.parse(path).getroot()
    assert root.tag == "robot" and root.get("name") == robot.model.name
    assert {e.tag for e in root} == {"disable_collisions"}
    assert all(e.get("reason") in ("Adjacent", "Default", "Always", "Never")
               and e.get("link1") != e.get("link2") for e in root)
    ours = link_pairs(path)
    assert len(ours) == len(report.entries) == len(root)  # one entry per link pair

    def pairs_by_link(g):
        frames = robot.model.frames
        return {frozenset((frames[g.geometryObjects[p.first].parentFrame].name,
                           frames[g.geometryObjects[p.second].parentFrame].name))
                for p in g.collisionPairs}

    g = robot.collision_model.clone()
    g.removeAllCollisionPairs()
    g.addAllCollisionPairs()
    before = pairs_by_link(g)
    pin.removeCollisionPairs(robot.model, g, str(path))
    after = pairs_by_link(g)
    assert after == before - set(ours)
    assert len(after) == report.enabled  # Pinocchio keeps exactly the enabled link pairs
    # and load_robot takes it in place of the shipped SRDF
    again = wbik.load_robot(name, srdf=str(path))
    assert again.srdf == str(path.resolve())
    assert pairs_by_link(again.collision_model) == after


@pytest.mark.parametrize("name", ["panda", "talos"])
def test_reasons_agree_with_the_counts(robots, generated, name):
    report, path = generated[name]
    assert report.samples == SAMPLES
    ours = link_pairs(path)
    counts = report.collisions
    # every link pair is either disabled or sampled, never both (bar the adjacent/default
    # ones, which are not sampled)
    assert report.link_pairs == len(ours) + report.enabled
    sampled = set(map(frozenset, counts))
    for pair, reason in ours.items():
        if reason in ("Adjacent", "Default"):
            assert pair not in sampled
        elif reason == "Never":
            assert counts[tuple(sorted(pair))] == 0
        else:
            assert counts[tuple(sorted(pair))] >= ALWAYS_FRACTION * SAMPLES
    enabled = [c for p, c in counts.items() if frozenset(p) not in ours]
    assert len(enabled) == report.enabled
    assert all(0 < c < ALWAYS_FRACTION * SAMPLES for c in enabled)
    assert sum(report.disabled.values()) == len(ours)
    assert report.disabled["Never"] > 0 and report.disabled["Adjacent"] > 0
    assert report.samples_per_second > 0 and report.seconds > 0
    text = path.read_text()
    assert f"never in collision in {SAMPLES} samples" in text
    if report.disabled["Always"]:
        assert f"of {SAMPLES} samples -->" in text


def test_adjacent_and_default_reasons_on_talos(generated):
    report, path = generated["talos"]
    ours = link_pairs(path)
    assert ours[frozenset(("arm_left_3_link", "arm_left_4_link"))] == "Adjacent"
    assert ours[frozenset(("arm_left_7_link", "gripper_left_base_link"))] == "Adjacent"
    assert ours[frozenset(("head_2_link", "rgbd_link"))] == "Adjacent"  # both on head_2_joint
    assert frozenset(("arm_left_3_link", "arm_left_5_link")) not in ours or \
        ours[frozenset(("arm_left_3_link", "arm_left_5_link"))] != "Adjacent"
    # the head and a foot never meet
    assert ours[frozenset(("head_2_link", "leg_left_6_link"))] == "Never"
    assert report.disabled["Adjacent"] == 160


def test_default_collisions_are_disabled_as_default(robots, tmp_path):
    """solo12's base hull overlaps its upper legs at the standing posture."""
    report = generate_srdf("solo12", 50, out=tmp_path / "solo.srdf", jobs=1)
    ours = link_pairs(tmp_path / "solo.srdf")
    default = {tuple(sorted(p)) for p, r in ours.items() if r == "Default"}
    assert default == {tuple(sorted(("base_link", f"{leg}_UPPER_LEG")))
                       for leg in ("FL", "FR", "HL", "HR")}
    assert report.disabled["Default"] == 4
    assert "Default: in collision at the default posture (standing)" in \
        (tmp_path / "solo.srdf").read_text()


def test_the_result_does_not_depend_on_jobs(generated, tmp_path):
    report, path = generated["panda"]  # made with two jobs
    single = generate_srdf("panda", SAMPLES, out=tmp_path / "one.srdf", seed=1, jobs=1)
    assert single.jobs == 1 and report.jobs == 2
    assert single.entries == report.entries and single.collisions == report.collisions
    assert (tmp_path / "one.srdf").read_text() == path.read_text()
    auto = generate_srdf("panda", SAMPLES, seed=1)  # jobs chosen from the first chunk's time
    assert auto.entries == report.entries and auto.collisions == report.collisions
    other_seed = generate_srdf("panda", SAMPLES, seed=2, jobs=1)
    assert other_seed.collisions != single.collisions


def test_broad_phase_sampler_equals_checking_every_pair(robots):
    """The sampler tests only pairs whose bounding boxes overlap: the same answer as
    pin.computeCollisions on every pair."""
    talos = robots("talos")
    geometry = collision_geometry(talos)
    layout = _Layout.of(talos, geometry)
    pairs = [p for group in layout.geometry_pairs for p in group]
    pair_link = [k for k, group in enumerate(layout.geometry_pairs) for _ in group]
    sampler = _Sampler(talos, geometry, pairs, pair_link, len(layout.link_pairs))
    full = pin.GeometryModel()  # every pair, checked by pin.computeCollisions
    for obj in geometry.geometryObjects:
        full.addGeometryObject(obj)
    for a, b in pairs:
        full.addCollisionPair(pin.CollisionPair(a, b))
    data, gdata = talos.model.createData(), full.createData()
    rng = np.random.default_rng(7)
    hits = 0
    for k in range(100):
        q = talos.q0 if k == 0 else talos.random_configuration(rng)
        pin.computeCollisions(talos.model, data, full, gdata, q, False)
        expected = {pair_link[k] for k, r in enumerate(gdata.collisionResults)
                    if r.isCollision()}
        assert sampler.colliding(q) == expected
        assert sampler.colliding(q, broad_phase=False) == expected
        hits += len(expected)
    assert hits > 100


def wbik_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "wbik", *args], capture_output=True, text=True,
                          timeout=300, cwd=cwd)


def test_srdf_command(tmp_path):
    out = tmp_path / "panda.srdf"
    res = wbik_cli("srdf", "panda", "--samples", "200", "--out", str(out), "--seed", "3",
                   "--jobs", "1")
    assert res.returncode == 0, res.stderr
    assert "55 link pairs" in res.stdout and "samples/s" in res.stdout
    assert "never" in res.stdout and str(out) in res.stdout
    assert link_pairs(out)
    for args, message in [
        (("srdf", "pandda", "--out", str(out)), "panda"),
        (("srdf", "panda", "--samples", "0", "--out", str(out)), "--samples"),
        (("srdf", "panda", "--out", str(tmp_path / "missing" / "x.srdf")), "does not exist"),
        (("srdf", "panda", "--jobs", "0", "--out", str(out)), "--jobs"),
        (("srdf", "planar3", "--out", str(out)), "no collision geometry"),
    ]:
        res = wbik_cli(*args)
        assert res.returncode == 2, (args, res.stderr)
        assert message in res.stderr and "Traceback" not in res.stderr
        assert res.stderr.startswith("wbik: error:")


def test_generate_srdf_rejects_bad_arguments(tmp_path):
    for kw, message in [({"samples": 0}, "samples"), ({"samples": 2.5}, "samples"),
                        ({"jobs": 0}, "jobs"), ({"out": tmp_path / "no" / "x.srdf"}, "folder")]:
        with pytest.raises(wbik.WbikError, match=message):
            generate_srdf("panda", **{"samples": 10, **kw})
