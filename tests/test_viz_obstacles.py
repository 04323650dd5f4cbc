"""Obstacles in `wbik run --record` replays: drawn, moved, and warning-coloured where the run's
CollisionLog says a pair involving them was within the influence distance.

The expectations come from an independent run of the same config (its ``CollisionLog``), not
from the viewer's own bookkeeping; the HTML is read back by decoding its Meshcat commands.
The Chromium check skips when /usr/bin/chromium or /usr/bin/chromedriver is missing.
"""

from __future__ import annotations

import base64
import re
from pathlib import Path

import numpy as np
import pytest
import umsgpack
from PIL import Image
from click.testing import CliRunner

import wbik
import wbik.config
import wbik.loop
from wbik.cli import main
from wbik.collision.obstacles import Obstacle
from wbik.viz import Viewer, as_shape, collision_view, sample
from wbik.viz.browser import CHROMEDRIVER, CHROMIUM
from wbik.viz.obstacles import obstacle_shape
from wbik.viz.scene import shape_parts

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
FPS = 30.0


def commands(html: str) -> list[dict]:
    """The Meshcat commands inlined in a static HTML page (base64 msgpack data: URLs)."""
    return [umsgpack.unpackb(base64.b64decode(m.group(1))) for m in
            re.finditer(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)]


def tracks(cmds: list[dict]) -> dict[tuple[str, str], list[tuple[float, list]]]:
    """(node path, property) -> [(frame, value)] of the page's animation."""
    out = {}
    for c in cmds:
        if c["type"] == "set_animation":
            for a in c["animations"]:
                for t in a["clip"]["tracks"]:
                    out[(a["path"], t["name"].lstrip("."))] = [(k["time"], k["value"])
                                                               for k in t["keys"]]
    return out


def value_at(keys: list[tuple[float, list]], frame: float) -> np.ndarray:
    """A track's value at ``frame`` (linear between keys, as three.js plays it)."""
    times = np.array([k[0] for k in keys])
    values = np.array([k[1] for k in keys], dtype=float)
    return np.array([np.interp(frame, times, values[:, j]) for j in range(values.shape[1])])


def record(config: Path, duration: float, out: Path, *extra: str):
    """The replay written by the CLI, and the CollisionLog of the same run done here."""
    result = CliRunner().invoke(main, ["run", str(config), "--duration", str(duration),
                                       "--record", str(out), "-q", *extra])
    assert result.exit_code == 0, result.output
    setup = wbik.config.load_setup(config, duration=duration)
    rec = wbik.loop.run_setup(setup)
    assert rec.collision is not None
    return out.read_text(), setup, rec


def near_flags(log, obstacle: str) -> list[bool]:
    """Per recorded q: is a pair involving ``obstacle`` within the influence distance?"""
    return [any(f"obstacle:{obstacle}" in pair.split("/") for pair in pairs)
            for pairs in log.near]


@pytest.fixture(scope="module")
def wall_replay(tmp_path_factory):
    out = tmp_path_factory.mktemp("obstacles") / "wall.html"
    return record(CONFIGS / "panda_obstacle.yaml", 0.2, out, "--show-collision")


@pytest.fixture(scope="module")
def ball_replay(tmp_path_factory):
    out = tmp_path_factory.mktemp("obstacles") / "ball.html"
    return record(CONFIGS / "panda_moving_obstacle.yaml", 2.0, out)


def check_warning_track(anim, log, name, n, dt):
    frames, idx = sample(n, dt, FPS)
    node = f"/meshcat/obstacles/{name}"
    expected = near_flags(log, name)
    for frame, i in zip(frames, idx):
        warning = value_at(anim[(f"{node}/warning", "scale")], frame)
        normal = value_at(anim[(f"{node}/normal", "scale")], frame)
        if expected[i]:
            assert np.allclose(warning, 1) and np.allclose(normal, 0), (name, frame)
        else:
            assert np.allclose(warning, 0) and np.allclose(normal, 1), (name, frame)
    return expected


# ---- the recorded HTML, decoded ---------------------------------------------------------------
def test_every_obstacle_is_drawn_with_a_warning_copy(wall_replay):
    html, setup, rec = wall_replay
    drawn = {c["path"] for c in commands(html) if c["type"] == "set_object"}
    for name in ("wall", "table", "post"):
        for copy in ("normal", "warning"):
            assert any(p.startswith(f"/meshcat/obstacles/{name}/{copy}/") for p in drawn), \
                (name, copy)
    # placed where the run had them (fixed: one transform, no animation track)
    cmds = commands(html)
    placed = {c["path"]: np.array(c["matrix"]).reshape(4, 4).T for c in cmds
              if c["type"] == "set_transform" and c["path"].startswith("/meshcat/obstacles/")}
    wall = placed["/meshcat/obstacles/wall"]
    assert np.allclose(wall[:3, 3], rec.collision.obstacles["wall"][0][:3, 3])
    assert np.allclose(wall[:3, 3], [0.52, 0.0, 0.55])
    assert ("/meshcat/obstacles/wall", "position") not in tracks(cmds)


def test_warning_copy_shown_where_the_log_says_near(wall_replay):
    html, setup, rec = wall_replay
    anim = tracks(commands(html))
    near = check_warning_track(anim, rec.collision, "wall", len(rec.q), rec.dt)
    assert any(near) and not all(near)  # the hand comes within d_i of the wall mid-run
    for name in ("table", "post"):
        check_warning_track(anim, rec.collision, name, len(rec.q), rec.dt)
    # --show-collision: robot geometries in a near pair get a warning copy, switched alike
    frames, idx = sample(len(rec.q), rec.dt, FPS)
    link = "panda_link7_0"
    flags = [any(link in pair.split("/") for pair in pairs) for pairs in rec.collision.near]
    assert any(flags)
    keys = anim[(f"/meshcat/pinocchio/collisions/{link}/warning", "scale")]
    for frame, i in zip(frames, idx):
        assert np.allclose(value_at(keys, frame), 1.0 if flags[i] else 0.0), frame


def test_moving_ball_moves_and_turns_warning_when_near(ball_replay):
    html, setup, rec = ball_replay
    anim = tracks(commands(html))
    keys = anim[("/meshcat/obstacles/ball", "position")]
    frames, idx = sample(len(rec.q), rec.dt, FPS)
    positions = np.array([value_at(keys, f) for f in frames])
    logged = np.array([rec.collision.obstacles["ball"][i][:3, 3] for i in idx])
    assert np.allclose(positions, logged, atol=1e-9)
    assert np.ptp(positions[:, 1]) > 0.3  # it crosses the workspace along y
    assert np.allclose(positions[0], [0.31, -0.4, 0.62])
    near = check_warning_track(anim, rec.collision, "ball", len(rec.q), rec.dt)
    assert any(near) and not near[0]


# ---- shapes, without a page -------------------------------------------------------------------
def test_mesh_and_plane_shapes(tmp_path):
    panda = wbik.load_robot("panda")
    stl = next(o.meshPath for o in panda.collision_model.geometryObjects
               if o.meshPath.lower().endswith(".stl"))
    shape = as_shape({"type": "mesh", "file": stl, "scale": 2.0})
    assert shape.kind == "mesh" and shape.scale == (2.0, 2.0, 2.0)
    [(sub, geom, placement)] = shape_parts(shape)
    assert geom.mesh_format == "stl" and np.allclose(np.diag(placement), [2, 2, 2, 1])
    with pytest.raises(wbik.WbikError):
        as_shape({"type": "mesh", "file": str(tmp_path / "missing.stl")})

    part = Obstacle("part", "mesh", file=stl)
    floor = Obstacle("floor", "plane")
    assert obstacle_shape(part).kind == "mesh"
    slab = obstacle_shape(floor)
    assert slab.kind == "box" and min(slab.size[:2]) >= 4.0 and slab.size[2] < 0.01
    assert slab.opacity < 1


def test_live_viewer_moves_and_colours_obstacles():
    setup = wbik.config.load_setup(CONFIGS / "panda_moving_obstacle.yaml", duration=0.1)
    rec = wbik.loop.run_setup(setup)
    view = collision_view(setup.scene, rec.collision)
    assert set(view["obstacles"]) == {"ball"}
    with Viewer(setup.robot) as viewer:
        for name, (shape, pose) in view["obstacles"].items():
            viewer.show_obstacle(name, shape, pose)
        n = len(rec.q)
        shown = viewer.animate(rec.q, rec.dt, speed=10.0, obstacles=view["obstacles"],
                               near={"ball": [i % 2 == 0 for i in range(n)]})
        assert shown >= 1
        viewer.set_near("ball", True)
        html = viewer.static_html()
    last = [c for c in commands(html) if c["type"] == "set_property"
            and c["path"] == "/meshcat/obstacles/ball/warning"]
    assert last and last[-1]["value"] == [1.0, 1.0, 1.0]


# ---- in Chromium ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    for path in (CHROMIUM, CHROMEDRIVER):
        if not Path(path).exists():
            pytest.skip(f"{path} is not installed (apt-get install chromium chromium-driver)")
    from wbik.viz.browser import Browser

    b = Browser((640, 480), profile_dir=tmp_path_factory.mktemp("chromium-profile"))
    try:
        yield b
    finally:
        b.quit()


def test_scene_tree_has_the_obstacles_and_switches_colour(browser, wall_replay, tmp_path):
    html, setup, rec = wall_replay
    path = tmp_path / "wall.html"
    path.write_text(html)
    browser.open(path)
    browser.wait_meshes(setup.robot.visual_model.ngeoms)
    browser.wait_animation()
    for name in ("wall", "table", "post"):
        for copy in ("normal", "warning"):
            assert browser.run(f"return viewer.scene_tree.find(['meshcat', 'obstacles', "
                               f"'{name}', '{copy}']).object.children.length") > 0
    near = near_flags(rec.collision, "wall")
    frames, idx = sample(len(rec.q), rec.dt, FPS)
    flags = [near[i] for i in idx]
    for k in (flags.index(True), flags.index(False)):
        browser.seek(frames[k] / FPS)
        i = idx[k]
        scale = browser.run("return viewer.scene_tree.find(['meshcat', 'obstacles', 'wall', "
                            "'warning']).object.scale.toArray();")
        assert np.allclose(scale, 1.0 if near[i] else 0.0, atol=0.01), (i, scale)  # shown or not
        browser.set_visible(["Grid"], False)
        shot = np.asarray(Image.open(browser.screenshot(tmp_path / f"wall_{k}.png"))
                          .convert("RGB"), dtype=int)
        red = ((shot[..., 0] > 150) & (shot[..., 1] < 80) & (shot[..., 2] < 80)).sum()
        if near[i]:  # the wall is drawn red, and it fills a good part of the view
            assert red > 0.05 * shot.shape[0] * shot.shape[1], red
        else:
            assert red < 0.005 * shot.shape[0] * shot.shape[1], red
