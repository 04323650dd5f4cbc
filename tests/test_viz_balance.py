"""The support polygon, the CoM and the contacts in `wbik run --record` replays and the live
viewer.

The expectations come from the run's ``BalanceLog`` (an independent run of the same config
for the CLI's replay) or from a hand-built log, not from the viewer's own bookkeeping; the
HTML is read back by decoding its Meshcat commands, the live viewer's commands by spying on
what it sends. The Chromium check skips when /usr/bin/chromium or /usr/bin/chromedriver is
missing.
"""

from __future__ import annotations

import base64
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import umsgpack
from click.testing import CliRunner
from PIL import Image
from scipy.spatial import ConvexHull

import wbik.config
import wbik.loop
from wbik.cli import main
from wbik.loop import BalanceLog
from wbik.viz import Viewer, balance_view, live, record_html, sample
from wbik.viz.balance import LIFT, NEAR_EDGE, distance_inside, shrink
from wbik.viz.browser import CHROMEDRIVER, CHROMIUM

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
FPS = 30.0
BALANCE = "/meshcat/balance"


# ---- helpers ----------------------------------------------------------------------------------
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


def objects(cmds: list[dict]) -> dict[str, dict]:
    """Path -> the three.js object sent there (set_object)."""
    return {c["path"]: c["object"] for c in cmds if c["type"] == "set_object"}


def positions(obj: dict) -> np.ndarray:
    """The vertices (k x 3) of a line's or mesh's buffer geometry."""
    array = obj["geometries"][0]["data"]["attributes"]["position"]["array"]
    return np.frombuffer(array.data, dtype=np.float32).reshape(-1, 3).astype(float)


def holding_sets(log) -> list[frozenset]:
    return [frozenset(name for name, poses in log.poses.items() if poses[i] is not None)
            for i in range(len(log.com))]


# ---- a short run of configs/g1_step.yaml: the left foot lifts at 1.2 s, lands at 2.4 s -------
G1_DURATION = 2.5


@pytest.fixture(scope="module")
def g1_run():
    setup = wbik.config.load_setup(CONFIGS / "g1_step.yaml", duration=G1_DURATION)
    rec = wbik.loop.run_setup(setup)
    assert rec.balance is not None
    return setup, rec


@pytest.fixture(scope="module")
def g1_replay(tmp_path_factory):
    out = tmp_path_factory.mktemp("balance") / "g1_step.html"
    result = CliRunner().invoke(main, ["run", str(CONFIGS / "g1_step.yaml"), "--duration",
                                       str(G1_DURATION), "--record", str(out), "-q"])
    assert result.exit_code == 0, result.output
    return commands(out.read_text())


def test_view_of_g1_step_follows_the_log(g1_run):
    setup, rec = g1_run
    log = rec.balance
    view = balance_view(log, setup.contacts)
    n = len(rec.q)
    assert view.n == n and view.margin == pytest.approx(0.01)
    assert np.allclose(view.com, np.array(log.com))
    # one polygon per span of the same holding contacts: both feet, the right, both again
    sets = holding_sets(log)
    switches = [i for i in range(1, n) if sets[i] != sets[i - 1]]
    assert len(switches) == 2 and switches[0] * rec.dt == pytest.approx(1.205)
    assert len(view.segments) == 3
    assert [s.first for s in view.segments] == [0, *switches]
    for i in range(n):
        segment = view.segments[view.segment_at[i]]
        assert np.array_equal(segment.vertices, log.polygon[i])
    # drawn at the soles' height (the support points 3.5 cm below the ankle frames)
    sole = log.poses["right_foot"][0][2, 3] - 0.035
    assert all(s.z == pytest.approx(sole + LIFT, abs=1e-6) for s in view.segments)
    # the shrunk polygon: its corners are the margin inside the polygon's edges
    for s in view.segments:
        assert s.shrunk is not None
        for v in s.shrunk:
            assert distance_inside(s.vertices, v) == pytest.approx(0.01, abs=1e-9)
    # the CoM stays > 5 mm inside the shrunk polygon in this run
    assert not any(view.near)
    assert min(log.distance_inside) - 0.01 > NEAR_EDGE
    # the left foot holds, lets go, and holds again 10 cm ahead; the right one never moves
    left, right = view.contacts["left_foot"], view.contacts["right_foot"]
    assert left.holding == [p is not None for p in log.poses["left_foot"]]
    assert not all(left.holding) and left.holding[0] and left.holding[-1]
    assert len(left.poses) == 2 and not right.moving and all(right.holding)
    assert left.poses[1][0, 3] - left.poses[0][0, 3] == pytest.approx(0.10, abs=1e-3)


def test_replay_draws_polygon_com_and_contacts(g1_replay, g1_run):
    setup, rec = g1_run
    view = balance_view(rec.balance, setup.contacts)
    drawn = objects(g1_replay)
    for k, segment in enumerate(view.segments):
        edge = drawn[f"{BALANCE}/polygon/{k}/edge"]
        assert edge["object"]["type"] == "LineLoop"
        P = positions(edge)
        assert np.allclose(P[:, :2], segment.vertices, atol=1e-6)
        assert np.allclose(P[:, 2], segment.z, atol=1e-6)
        assert drawn[f"{BALANCE}/polygon/{k}/fill"]["object"]["type"] == "Mesh"
        margin = drawn[f"{BALANCE}/polygon/{k}/margin"]
        assert margin["object"]["type"] == "LineLoop"
        assert np.allclose(positions(margin)[:, :2], segment.shrunk, atol=1e-6)
    assert f"{BALANCE}/polygon/3/edge" not in drawn
    assert drawn[f"{BALANCE}/com/sphere"]["geometries"][0]["type"] == "SphereGeometry"
    for copy in ("normal", "warning"):
        assert f"{BALANCE}/com_projection/{copy}/disc" in drawn
    for name in ("left_foot", "right_foot"):
        assert f"{BALANCE}/contacts/{name}/marker/x" in drawn
        assert drawn[f"{BALANCE}/contacts/{name}/marker/footprint"]["object"]["type"] \
            == "LineLoop"


def test_replay_switches_polygon_and_contact_markers(g1_replay, g1_run):
    setup, rec = g1_run
    log = rec.balance
    anim = tracks(g1_replay)
    frames, idx = sample(len(rec.q), rec.dt, FPS)
    sets = holding_sets(log)
    shown = []
    for frame, i in zip(frames, idx):
        scales = [value_at(anim[(f"{BALANCE}/polygon/{k}", "scale")], frame)
                  for k in range(3)]
        on = [k for k, s in enumerate(scales) if np.allclose(s, 1.0)]
        assert len(on) == 1 and all(np.allclose(s, 0.0) for k, s in enumerate(scales)
                                    if k not in on), (frame, scales)
        shown.append(on[0])
        left = value_at(anim[(f"{BALANCE}/contacts/left_foot/marker", "scale")], frame)
        assert np.allclose(left, 1.0 if "left_foot" in sets[i] else 0.0), (frame, i)
        right = value_at(anim[(f"{BALANCE}/contacts/right_foot/marker", "scale")], frame)
        assert np.allclose(right, 1.0)
        com = value_at(anim[(f"{BALANCE}/com", "position")], frame)
        assert np.allclose(com, log.com[i], atol=1e-6)
        projection = value_at(anim[(f"{BALANCE}/com_projection", "position")], frame)
        assert np.allclose(projection[:2], log.com[i][:2], atol=1e-6)
    # the polygon shown changes exactly where the contacts switch, and nowhere else
    changes = [k for k in range(1, len(shown)) if shown[k] != shown[k - 1]]
    contact_changes = [k for k in range(1, len(idx)) if sets[idx[k]] != sets[idx[k - 1]]]
    assert changes == contact_changes and len(changes) == 2
    assert shown[0] == 0 and shown[-1] == 2
    # hidden during the swing, shown again after landing, where it landed
    times = frames / FPS
    swing = [k for k, t in enumerate(times) if 1.25 < t < 2.35]
    assert swing and all("left_foot" not in sets[idx[k]] for k in swing)
    keys = anim[(f"{BALANCE}/contacts/left_foot", "position")]
    before = log.poses["left_foot"][0][:3, 3]
    after = log.poses["left_foot"][-1][:3, 3]
    assert np.allclose(value_at(keys, frames[0]), before, atol=1e-6)
    assert np.allclose(value_at(keys, frames[-1]), after, atol=1e-6)
    assert (f"{BALANCE}/contacts/right_foot", "position") not in anim  # fixed: placed once


def test_run_without_contacts_draws_none_of_it(tmp_path):
    out = tmp_path / "panda.html"
    result = CliRunner().invoke(main, ["run", str(CONFIGS / "panda_reach.yaml"), "--duration",
                                       "0.05", "--record", str(out), "-q"])
    assert result.exit_code == 0, result.output
    cmds = commands(out.read_text())
    assert not [c for c in cmds if c.get("path", "").startswith(BALANCE)]
    assert not [p for p in tracks(cmds) if p[0].startswith(BALANCE)]
    assert balance_view(None) is None


def test_point_contacts_of_solo12():
    setup = wbik.config.load_setup(CONFIGS / "solo12_body.yaml", duration=0.05)
    rec = wbik.loop.run_setup(setup)
    view = balance_view(rec.balance, setup.contacts)
    assert set(view.contacts) == {"FL", "FR", "HL", "HR"}
    assert len(view.segments) == 1 and view.segments[0].vertices.shape == (4, 2)
    feet_z = [rec.balance.poses[name][0][2, 3] for name in view.contacts]
    assert view.segments[0].z == pytest.approx(min(feet_z) + LIFT)
    for track in view.contacts.values():  # a flat disc at the held point, world-aligned
        assert track.type == "point" and not track.moving and all(track.holding)
        assert np.allclose(track.poses[0][:3, :3], np.eye(3))


def test_shrink():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert np.allclose(shrink(square, 0.1), [[0.1, 0.1], [0.9, 0.1], [0.9, 0.9], [0.1, 0.9]])
    assert np.allclose(shrink(square[::-1], 0.25)[:, 0].max(), 0.75)  # clockwise too
    assert shrink(square, 0.5) is None and shrink(square, 0.7) is None
    triangle = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]])  # inradius 1
    assert shrink(triangle, 0.99) is not None and shrink(triangle, 1.01) is None
    assert distance_inside(square, [0.5, 0.2]) == pytest.approx(0.2)
    assert distance_inside(square, [1.5, 0.5]) == pytest.approx(-0.5)


# ---- a hand-built log, in the live viewer, a recording and Chromium ---------------------------
N = 31
DT = 1.0 / FPS  # one recorded configuration per frame
SOLE = np.array([[x, y, -0.02] for x in (-0.08, 0.08) for y in (-0.04, 0.04)])
FOOT_Z = -0.5
MARGIN = 0.01


def _pose(x, y):
    T = np.eye(4)
    T[:3, 3] = [x, y, FOOT_Z]
    return T


def hand_built() -> tuple[BalanceLog, list]:
    """Two feet: both hold for q 0-9, the right alone 10-19, both again 20-27 (the left 10 cm
    ahead), none 28-30. The CoM comes within 5 mm of the shrunk polygon's edge at q 9 (the
    left edge) and q 27 (the front one), nowhere else."""
    log = BalanceLog({"left": "surface", "right": "surface"}, MARGIN)
    contacts = [SimpleNamespace(name=name, points=SOLE) for name in ("left", "right")]
    for i in range(N):
        left = _pose(0.0, 0.1) if i < 10 else _pose(0.1, 0.1) if 20 <= i < 28 else None
        right = _pose(0.0, -0.1) if i < 28 else None
        if i < 10:
            com = [0.0, 0.13 * i / 9, 0.3]
        elif i < 20:
            com = [0.0, -0.1, 0.3]
        else:
            com = [0.14 * min(i - 20, 7) / 7, 0.0, 0.3]
        log.com.append(np.array(com))
        points = [T[:3, :3] @ p + T[:3, 3] for T in (left, right) if T is not None
                  for p in SOLE]
        log.poses.setdefault("left", []).append(left)
        log.poses.setdefault("right", []).append(right)
        if points:
            hull = ConvexHull(np.array(points)[:, :2])
            log.polygon.append(np.array(points)[hull.vertices, :2])
            d = np.min(-hull.equations[:, 2] - hull.equations[:, :2] @ np.array(com[:2]))
            log.distance_inside.append(float(d))
        else:
            log.polygon.append(np.zeros((0, 2)))
            log.distance_inside.append(float("nan"))
    return log, contacts


@pytest.fixture(scope="module")
def hand():
    log, contacts = hand_built()
    view = balance_view(log, contacts)
    expected_near = [bool(d - MARGIN < NEAR_EDGE) for d in log.distance_inside]
    return log, view, expected_near


def test_hand_built_view(hand):
    log, view, near = hand
    assert [(s.first, s.last) for s in view.segments] == [(0, 9), (10, 19), (20, 27)]
    assert view.segment_at[28:] == [None] * 3
    assert view.near == near
    assert [i for i in range(N) if near[i]] == [9, 27]
    assert np.allclose(view.plane, FOOT_Z - 0.02)  # carried over q 28-30, when none holds
    assert view.contacts["left"].holding == [i < 10 or 20 <= i < 28 for i in range(N)]


class Spy:
    """Records (type, path, value) of each command the viewer sends to Meshcat."""

    def __init__(self, viewer):
        self.sent, window = [], viewer.vis.window
        self._send = window.send
        window.send = self

    def __call__(self, command):
        d = command.lower()
        self.sent.append((d["type"], d["path"], d.get("value")))
        return self._send(command)

    def paths(self, kind: str, path: str) -> int:
        return sum(1 for t, p, _ in self.sent if t == kind and p == path)


def test_live_viewer_sends_only_what_changes(robots, hand):
    log, view, near = hand
    robot = robots("ur5")
    qs = [robot.q0] * N
    with Viewer(robot, camera=None) as viewer:
        spy = Spy(viewer)
        viewer.show_balance(view)
        drawn = {p for t, p, _ in spy.sent if t == "set_object"}
        assert {f"{BALANCE}/polygon/{k}/edge" for k in range(3)} <= drawn
        spy.sent.clear()
        for i in range(N):
            viewer.balance_at(i)
        assert not [c for c in spy.sent if c[0] == "set_object"]  # nothing rebuilt
        assert spy.paths("set_transform", f"{BALANCE}/com") == N
        assert spy.paths("set_transform", f"{BALANCE}/com_projection") == N
        # the polygon shown switches at q 10, 20 and 28 only: one hidden, one shown
        switches = [(p, v) for t, p, v in spy.sent
                    if t == "set_property" and p.startswith(f"{BALANCE}/polygon/")]
        assert switches == [(f"{BALANCE}/polygon/0", [0.0] * 3),
                            (f"{BALANCE}/polygon/1", [1.0] * 3),
                            (f"{BALANCE}/polygon/1", [0.0] * 3),
                            (f"{BALANCE}/polygon/2", [1.0] * 3),
                            (f"{BALANCE}/polygon/2", [0.0] * 3)]
        # the left marker: hidden at q 10, shown at 20 (moved ahead first), hidden at 28
        marker = [v for t, p, v in spy.sent
                  if t == "set_property" and p == f"{BALANCE}/contacts/left/marker"]
        assert marker == [[0.0] * 3, [1.0] * 3, [0.0] * 3]
        assert spy.paths("set_transform", f"{BALANCE}/contacts/left") == 1
        assert spy.paths("set_property", f"{BALANCE}/contacts/right/marker") == 1  # at q 28
        warning = [v for t, p, v in spy.sent
                   if t == "set_property" and p == f"{BALANCE}/com_projection/warning"]
        flips = sum(near[i] != near[i - 1] for i in range(1, N))
        assert len(warning) == flips and warning[0] == [1.0] * 3  # on at q 9
        # animate draws and follows it too; the last configuration is shown at the end
        spy.sent.clear()
        viewer.show_balance(None)
        viewer.animate(qs, DT, speed=10.0, balance=view)
        assert f"{BALANCE}/com/sphere" in {p for t, p, _ in spy.sent if t == "set_object"}
        last = [v for t, p, v in spy.sent
                if t == "set_property" and p == f"{BALANCE}/contacts/left/marker"]
        assert last[-1] == [0.0] * 3
    # what `wbik run --viz` calls, with no page to wait for
    assert live(robot, qs, DT, speed=10.0, wait=0, balance=view, echo=lambda _msg: None)


@pytest.fixture(scope="module")
def hand_replay(robots, hand, tmp_path_factory):
    log, view, near = hand
    robot = robots("ur5")
    path = record_html(robot, [robot.q0] * N, DT,
                       tmp_path_factory.mktemp("balance") / "hand.html", balance=view)
    return path, commands(path.read_text())


def test_hand_built_replay(hand, hand_replay):
    log, view, near = hand
    _path, cmds = hand_replay
    anim = tracks(cmds)
    frames, idx = sample(N, DT, FPS)
    assert list(idx) == list(range(N))
    for frame, i in zip(frames, idx):
        for k in range(3):
            scale = value_at(anim[(f"{BALANCE}/polygon/{k}", "scale")], frame)
            assert np.allclose(scale, 1.0 if view.segment_at[i] == k else 0.0), (i, k)
        warning = value_at(anim[(f"{BALANCE}/com_projection/warning", "scale")], frame)
        normal = value_at(anim[(f"{BALANCE}/com_projection/normal", "scale")], frame)
        assert np.allclose(warning, near[i]) and np.allclose(normal, not near[i]), i
        for name in ("left", "right"):
            scale = value_at(anim[(f"{BALANCE}/contacts/{name}/marker", "scale")], frame)
            assert np.allclose(scale, log.poses[name][i] is not None), (name, i)
        projection = value_at(anim[(f"{BALANCE}/com_projection", "position")], frame)
        assert np.allclose(projection, [*log.com[i][:2], FOOT_Z - 0.02 + LIFT], atol=1e-6)


# ---- in Chromium ------------------------------------------------------------------------------
def pixels(path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB"), dtype=int)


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


def test_in_chromium(browser, robots, hand, hand_replay, tmp_path):
    log, view, near = hand
    path, _cmds = hand_replay
    browser.open(path)
    browser.wait_meshes(robots("ur5").visual_model.ngeoms)
    browser.wait_animation()
    for path in (["Grid"], ["Axes"], ["meshcat", "balance", "com"],
                 ["meshcat", "balance", "com_projection"]):
        browser.set_visible(path, False)  # what is left of the balance: polygon, contacts
    find = "return viewer.scene_tree.find(arguments[0]).object"
    edge = browser.run(find + ".children[0].type;", ["meshcat", "balance", "polygon", "0",
                                                      "edge"])
    assert edge == "LineLoop"
    drawn = {}
    for i in (5, 15, 29):
        browser.seek(i / FPS)
        scales = [browser.run(find + ".scale.toArray();", ["meshcat", "balance", "polygon",
                                                            str(k)]) for k in range(3)]
        assert [round(s[0]) for s in scales] == [int(view.segment_at[i] == k)
                                                 for k in range(3)], (i, scales)
        left = browser.run(find + ".scale.toArray();", ["meshcat", "balance", "contacts",
                                                         "left", "marker"])
        assert round(left[0]) == int(log.poses["left"][i] is not None), (i, left)
        shown = pixels(browser.screenshot(tmp_path / f"q{i}.png"))
        browser.set_visible(["meshcat", "balance"], False)
        hidden = pixels(browser.screenshot(tmp_path / f"q{i}_hidden.png"))
        browser.set_visible(["meshcat", "balance"], True)
        drawn[i] = int((np.abs(shown - hidden).sum(axis=2) > 30).sum())
    # the polygon (both feet, then the right one) and the markers are seen; nothing when no
    # contact holds
    assert drawn[5] > 1.5 * drawn[15] > 300, drawn
    assert drawn[29] == 0, drawn
