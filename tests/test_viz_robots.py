"""Every robot of example-robot-data drawn complete in a real (headless) Chromium: each visual
object of the model is built by the page, drawn (every triangle of it, with a material that
shows), and its world-space box, read from the page's three.js scene, is within 1 cm of the
box of Coal's own copy of the geometry at the same configuration. A recorded replay ends on
the run's last configuration.

One browser (fresh profile in a tmp dir) serves all robots, each loaded in turn with its own
viewer; the page hides the robot while its meshes arrive (software WebGL redraws the whole
scene for every mesh that arrives otherwise) and shows it again before one render with every
draw call counted. Mesh files shared by several robots are read once (``wbik.viz.meshes``'
cache). Skipped, with the reason, only when /usr/bin/chromium or /usr/bin/chromedriver is
missing; an example-robot-data robot this Pinocchio cannot load (an SDF model without
SDFormat) is skipped with wbik's error.
"""

from __future__ import annotations

import base64
import re
import time
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest
import umsgpack

import wbik
from wbik.robot import example_robot_data_names
from wbik.viz import Viewer, record_html, scene
from wbik.viz.browser import CHROMEDRIVER, CHROMIUM

TOLERANCE = 0.01  # m, between the page's box of an object and Coal's
BUILD_TIMEOUT = 60.0  # s for a robot's meshes to be built once the page has them all
SIZE = (320, 240)

_HAS_MARKER = ("return !!(typeof viewer !== 'undefined' && viewer.scene_tree.children['meshcat']"
               " && viewer.scene_tree.children['meshcat'].children['wbik_test_marker']);")


# ---- Coal's side ------------------------------------------------------------------------------
def coal_boxes(model: pin.Model, geom_model: pin.GeometryModel, q) -> list[tuple]:
    """World box (lo, hi) of each geometry object at q, from Coal's copy of it: the mesh
    vertices Pinocchio loaded (with meshScale applied), or the primitive's exact extent."""
    data = model.createData()
    gdata = pin.GeometryData(geom_model)
    pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
    pin.updateGeometryPlacements(model, data, geom_model, gdata)
    boxes = []
    for k, obj in enumerate(geom_model.geometryObjects):
        M, g = gdata.oMg[k], obj.geometry
        R, t = M.rotation, M.translation
        s = np.asarray(obj.meshScale, dtype=float)  # primitives are drawn scaled by it
        if isinstance(g, coal.BVHModelBase):
            W = np.asarray(g.vertices(), dtype=float) @ R.T + t
            boxes.append((W.min(axis=0), W.max(axis=0)))
            continue
        if isinstance(g, coal.Box):
            e = np.abs(R) @ (np.asarray(g.halfSide) * np.abs(s))
        elif isinstance(g, coal.Sphere) and np.allclose(np.abs(s), abs(s[0])):
            e = np.full(3, g.radius * abs(s[0]))
        elif isinstance(g, coal.Cylinder) and np.allclose(np.abs(s), 1.0):
            a = R[:, 2]  # its axis
            e = np.abs(a) * g.halfLength + g.radius * np.sqrt(np.clip(1.0 - a * a, 0.0, 1.0))
        elif isinstance(g, coal.Capsule) and np.allclose(np.abs(s), 1.0):
            e = np.abs(R[:, 2]) * g.halfLength + g.radius
        else:
            raise AssertionError(f"{obj.name}: no exact box for {type(g).__name__} "
                                 f"scaled {s}")
        boxes.append((t - e, t + e))
    return boxes


def node_path(obj) -> list[str]:
    """The page's scene-tree path of a visual object (Pinocchio's viewer names it so)."""
    return ["meshcat", scene.ROOT, "visuals", *[p for p in obj.name.split("/") if p]]


def check_objects(browser, robot: wbik.Robot, q) -> tuple[list[str], float]:
    """What is wrong with the page's visual objects of ``robot`` shown at q (empty list:
    nothing), and the largest box error (m)."""
    geom_model = robot.visual_model
    paths = [node_path(obj) for obj in geom_model.geometryObjects]
    deadline = time.monotonic() + BUILD_TIMEOUT
    while True:  # textured meshes are built once their images have decoded
        report = browser.object_report(paths)
        if all(r["built"] for r in report) or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    boxes = coal_boxes(robot.model, geom_model, q)
    problems, worst = [], 0.0
    for obj, r, (lo, hi) in zip(geom_model.geometryObjects, report, boxes):
        what = f"{obj.name} ({Path(obj.meshPath).name or type(obj.geometry).__name__})"
        if not r["built"]:
            problems.append(f"{what}: never built")
            continue
        if not r["visible"] or not r["meshes"] or not r["triangles"]:
            problems.append(f"{what}: built but nothing to draw ({r})")
            continue
        if r["drawn"] < r["triangles"] or r["opacity"] <= 0.05:
            problems.append(f"{what}: {r['drawn']:g} of {r['triangles']:g} triangles drawn, "
                            f"lowest opacity {r['opacity']:g}")
            continue
        err = max(np.abs(np.array(r["lo"]) - lo).max(), np.abs(np.array(r["hi"]) - hi).max())
        worst = max(worst, float(err))
        if err > TOLERANCE:
            problems.append(f"{what}: box {np.round(r['lo'], 4)}..{np.round(r['hi'], 4)} in "
                            f"the page, {np.round(lo, 4)}..{np.round(hi, 4)} in Coal")
    return problems, worst


def page_commands(html: str) -> list[dict]:
    """The Meshcat commands inlined in a static page, in the page's order."""
    return [umsgpack.unpackb(base64.b64decode(m.group(1))) for m in
            re.finditer(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)]


def console_errors(browser) -> list[str]:
    """The page's console messages that say something failed (Meshcat's merge, a script)."""
    try:
        entries = browser.driver.get_log("browser")
    except Exception:  # noqa: BLE001 (a driver without logs)
        return []
    return [e["message"] for e in entries
            if "Uncaught" in e["message"] or "mergeBufferGeometries" in e["message"]]


# ---- fixtures ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    for path in (CHROMIUM, CHROMEDRIVER):
        if not Path(path).exists():
            reason = f"{path} is not installed (apt-get install chromium chromium-driver)"
            print(f"test_viz_robots: skipping browser tests: {reason}")
            pytest.skip(reason)
    from wbik.viz.browser import Browser

    b = Browser(SIZE, profile_dir=tmp_path_factory.mktemp("chromium-profile"))
    try:
        yield b
    finally:
        b.quit()


def load_example(name: str) -> wbik.Robot:
    """example-robot-data's own model (not the registry's entry of the same name)."""
    try:
        return wbik.load_robot({"example_robot_data": name})
    except wbik.WbikError as exc:
        if "SDF" in str(exc):
            pytest.skip(str(exc))
        raise


# ---- the tests --------------------------------------------------------------------------------
@pytest.mark.parametrize("name", example_robot_data_names())
def test_every_visual_object_is_drawn_where_coal_has_it(browser, name):
    robot = load_example(name)
    geom = robot.visual_model
    if geom is None or geom.ngeoms == 0:
        return  # nothing to draw (simple_humanoid has no visual geometry)
    q = robot.random_configuration(np.random.default_rng(3))
    if robot.floating_base:  # somewhere off the origin, turned
        q[:3] = [0.3, -0.2, 0.4]
        q[3:7] = pin.Quaternion(pin.exp3(np.array([0.3, -0.5, 0.8]))).coeffs()
    viewer = Viewer(robot, camera=None)
    try:
        viewer.display(q)
        viewer.vis.set_property("visible", False)  # while the meshes arrive (see above)
        console_errors(browser)  # (drains the log of earlier pages)
        browser.open(viewer.url)
        assert viewer.wait_for_browser(30)
        viewer.vis["wbik_test_marker"].set_property("visible", False)  # after the scene
        deadline = time.monotonic() + BUILD_TIMEOUT
        while not browser.run(_HAS_MARKER):
            assert time.monotonic() < deadline, "the page never got the whole scene"
            time.sleep(0.05)
        browser.run("viewer.scene_tree.children['meshcat'].object.visible = true;")
        problems, worst = check_objects(browser, robot, q)
        errors = console_errors(browser)
    finally:
        viewer.close()
        browser.open("about:blank")
    assert not problems, f"{name}: {len(problems)} of {geom.ngeoms} visual objects:\n  " + \
        "\n  ".join(problems)
    assert not errors, errors
    print(f"{name}: {geom.ngeoms} objects, largest box error {worst * 1000:.3f} mm")


@pytest.mark.parametrize("duration", [0.1, 1.5])
def test_replay_ends_on_the_last_configuration(browser, tmp_path, duration):
    """A short replay ends while the page is still building its meshes, a longer one after:
    either way the robot then stays at the run's last configuration, not the first."""
    robot = load_example("ur5")
    rng = np.random.default_rng(11)
    start, end = robot.random_configuration(rng), robot.random_configuration(rng)
    n = int(round(duration / 0.01)) + 1
    qs = [start + (end - start) * k / (n - 1) for k in range(n)]
    path = record_html(robot, qs, 0.01, tmp_path / "replay.html")
    # the page applies its commands in order, the animation last (meshcat's own page applies
    # them as their fetch() calls resolve: placements could arrive after a short replay ended)
    kinds = [c["type"] for c in page_commands(path.read_text())]
    assert kinds.count("set_animation") == 1 and kinds[-1] == "set_animation", kinds[-3:]

    browser.open(path)
    assert browser.wait_animation() == pytest.approx(duration, abs=1e-6)
    deadline = time.monotonic() + 30
    while browser.run("return viewer.animator.playing;"):
        assert time.monotonic() < deadline, "the replay never ended"
        time.sleep(0.05)
    time.sleep(0.3)  # a few more frames: nothing may move it back
    try:
        problems, _ = check_objects(browser, robot, qs[-1])
        assert not problems, "\n".join(problems)
        # and it did play: at the first configuration every box would be elsewhere
        moved, _ = check_objects(browser, robot, qs[0])
        assert len(moved) >= robot.visual_model.ngeoms // 2, moved
    finally:
        browser.open("about:blank")


# ---- no browser needed ------------------------------------------------------------------------
def mesh_file(robot: wbik.Robot, name: str) -> str:
    """The mesh file of a robot's visual object whose file is called ``name``."""
    for obj in robot.visual_model.geometryObjects:
        if Path(obj.meshPath).name == name:
            return obj.meshPath
    raise AssertionError(f"{robot.name} has no visual mesh {name}")


@pytest.mark.parametrize("robot_name, file", [
    ("icub", "icub_chest.dae"),          # sub-meshes with different attributes: never built
    ("icub", "icub_l_foot.dae"),         # sub-meshes with two materials: built, not drawn
    ("alex_sake_hands", "SakePalmLink.obj"),  # OBJ groups with different attributes
])
def test_a_mesh_file_becomes_one_buffer_with_flat_materials(robot_name, file):
    from wbik.viz import meshes

    robot = load_example(robot_name)
    path = mesh_file(robot, file)
    data = meshes.read_mesh(path, looks=True)
    assert data is not None
    n = len(data.positions)
    assert data.normals.shape == (n, 3) and (data.uv is None or data.uv.shape == (n, 2))
    assert data.triangles.max() < n
    # the groups tile the triangles, each with one material
    covered = 0
    for first, count, k in data.groups:
        assert first == covered and count > 0 and 0 <= k < len(data.looks)
        covered += count
    assert covered == len(data.triangles)
    lowered = meshes.looks_mesh(data).lower()
    material = lowered["object"]["material"]
    assert isinstance(material, list) and all(isinstance(m, str) for m in material)
    assert {m["uuid"] for m in lowered["materials"]} == set(material)
    assert len(lowered["geometries"][0]["data"]["groups"]) == len(data.groups)
    # the same file again comes from the cache
    assert meshes.read_mesh(path, looks=True) is data
    obj = next(o for o in robot.visual_model.geometryObjects if o.meshPath == path)
    assert meshes.matches_coal(data, obj)


@pytest.mark.parametrize("name", ["human", "talos", "ur5"])
def test_camera_framing_covers_every_object(name):
    """The points the camera frames span Coal's boxes of all visual objects (the human's
    meshes have meshScale ~0.006 applied at loading: applied again, they shrank to nothing
    and the head was cut off)."""
    robot = load_example(name)
    q = robot.q0
    points = scene.geometry_points(robot.model, robot.visual_model, q)
    boxes = coal_boxes(robot.model, robot.visual_model, q)
    lo = np.min([b[0] for b in boxes], axis=0)
    hi = np.max([b[1] for b in boxes], axis=0)
    assert np.all(points.min(axis=0) <= lo + 1e-6) and np.all(points.max(axis=0) >= hi - 1e-6)
    # and not much more (the corners of each object's own box, turned)
    assert np.all(points.max(axis=0) - points.min(axis=0) <= 1.5 * (hi - lo) + 0.05)
