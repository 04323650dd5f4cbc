"""wbik.viz: the loopback Meshcat server, HTML replays and the live viewer, checked in a real
(headless) Chromium.

The browser tests need the Debian packages ``chromium`` and ``chromium-driver`` and are skipped,
with the reason, only when /usr/bin/chromium or /usr/bin/chromedriver is missing. One browser
(fresh profile in a tmp dir) serves all of them and is always quit.
"""

from __future__ import annotations

import ipaddress
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import wbik
import wbik.config
import wbik.loop
from wbik.viz import Shape, TargetLog, Viewer, as_shape, record_html, sample, targets_of
from wbik.viz.browser import CHROMEDRIVER, CHROMIUM
from wbik.viz.scene import decompose

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
SIZE = (640, 480)
ROBOT_PATH = ["meshcat", "pinocchio", "visuals"]


# ---- helpers ----------------------------------------------------------------------------------
def listening_addresses(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every TCP socket that process ``pid`` listens on, from /proc."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            link = os.readlink(fd)
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    found = []
    for table, family in (("tcp", 4), ("tcp6", 6)):
        path = Path(f"/proc/net/{table}")
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            fields = line.split()
            local, state, inode = fields[1], fields[3], fields[9]
            if state != "0A" or inode not in inodes:  # 0A: LISTEN
                continue
            hex_ip, hex_port = local.split(":")
            raw = bytes.fromhex(hex_ip)
            if family == 4:
                ip = str(ipaddress.IPv4Address(raw[::-1]))
            else:  # four little-endian 32-bit words
                words = b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4))
                ip = str(ipaddress.IPv6Address(words))
            found.append((ip, int(hex_port, 16)))
    return found


def is_loopback(ip: str) -> bool:
    return ipaddress.ip_address(ip).is_loopback


def gone(pid: int, timeout: float = 5.0) -> bool:
    """True once no process ``pid`` exists (or only a zombie whose parent is not us)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (ProcessLookupError, FileNotFoundError):
            return True
        if state == "Z":  # exited, waiting for a reaper that is not us
            return True
        time.sleep(0.05)
    return False


def pixels(path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"), dtype=np.int16)


def changed(a: np.ndarray, b: np.ndarray, threshold: int = 40) -> np.ndarray:
    """Mask of the pixels that differ between two screenshots by more than ``threshold``."""
    return np.abs(a - b).sum(axis=2) > threshold


def robot_pixels(browser, shot: Path) -> tuple[int, tuple[int, int, int, int]]:
    """Non-background pixels of the robot in ``shot``: compared with the same view with the
    robot hidden. Returns the count and the box (rows, columns) they fill."""
    background = shot.with_name(shot.stem + "_background.png")
    browser.set_visible(ROBOT_PATH, False)
    browser.screenshot(background)
    browser.set_visible(ROBOT_PATH, True)
    mask = changed(pixels(shot), pixels(background))
    if not mask.any():
        return 0, (0, 0, 0, 0)
    rows, cols = np.nonzero(mask)
    return int(mask.sum()), (rows.min(), rows.max(), cols.min(), cols.max())


def check_robot_drawn(browser, shot: Path) -> None:
    count, (r0, r1, c0, c1) = robot_pixels(browser, shot)
    h, w = SIZE[1], SIZE[0]
    assert count > 0.02 * w * h, f"only {count} robot pixels in {shot}"
    # the robot is framed: its pixels span a good part of the view, around the middle
    assert r1 - r0 > 0.3 * h and c1 - c0 > 0.15 * w, (r0, r1, c0, c1)
    assert r0 < h / 2 < r1 and c0 < w / 2 < c1, (r0, r1, c0, c1)


# ---- fixtures ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    for path in (CHROMIUM, CHROMEDRIVER):
        if not Path(path).exists():
            reason = f"{path} is not installed (apt-get install chromium chromium-driver)"
            print(f"test_viz: skipping browser tests: {reason}")
            pytest.skip(reason)
    from wbik.viz.browser import Browser

    b = Browser(SIZE, profile_dir=tmp_path_factory.mktemp("chromium-profile"))
    try:
        yield b
    finally:
        b.quit()


@pytest.fixture(scope="module")
def panda():
    return wbik.load_robot("panda")


# ---- no browser needed ------------------------------------------------------------------------
def test_decompose_keeps_mirrored_scales():
    rng = np.random.default_rng(1)
    for scale in ([1, 1, 1], [1, -1, 1], [0.5, 2, -1], [-1, -1, -1]):
        M = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))
        T = M.homogeneous @ np.diag([*scale, 1.0])
        p, (x, y, z, w), s = decompose(T)
        R = pin.Quaternion(w, x, y, z).toRotationMatrix()
        assert np.linalg.det(R) == pytest.approx(1.0)
        # three.js composes T = [R diag(s) | p]
        assert np.allclose(R @ np.diag(s), T[:3, :3]) and np.allclose(p, T[:3, 3])


def test_sample_subsamples_to_the_display_rate():
    frames, idx = sample(201, 0.005, 30)  # a 1 s run of 5 ms ticks
    assert len(frames) == 31 and idx[0] == 0 and idx[-1] == 200
    assert np.allclose(frames / 30, idx * 0.005, atol=0.0026)  # nearest tick to each frame
    frames, idx = sample(11, 0.01, 30)  # 0.1 s: 3 whole frames, then the end at frame 3.0
    assert idx[-1] == 10 and frames[-1] == pytest.approx(3.0)
    frames, idx = sample(8, 0.01, 30)  # 0.07 s: the last key at its own time, frame 2.1
    assert list(idx) == [0, 3, 7, 7] and frames[-1] == pytest.approx(2.1)
    assert list(sample(1, 0.005, 30)[1]) == [0]


def test_targets_of_and_shapes():
    setup = wbik.config.load_setup(CONFIGS / "talos_reach.yaml", duration=0.01)
    targets = targets_of(setup.tasks)
    assert set(targets) == {"left_foot", "right_foot", "com", "left_hand"}
    assert isinstance(targets["left_hand"], pin.SE3)
    assert np.shape(targets["com"]) == (3,)
    assert as_shape({"type": "box", "size": [0.1, 0.2, 0.3]}) == Shape.box((0.1, 0.2, 0.3))
    assert as_shape({"type": "capsule", "radius": 0.05, "length": 0.2}).kind == "capsule"
    for bad in ({"type": "cone", "radius": 1}, {"type": "sphere"},
                {"type": "sphere", "radius": -1}, {"type": "box", "size": [1, 2]}):
        with pytest.raises(wbik.WbikError):
            as_shape(bad)


_ORPHAN = """
import os, sys, time
from wbik.viz.process import ServerProcess
server = ServerProcess()
print(server.pid, flush=True)
{action}
"""


@pytest.mark.parametrize("action", ["os.kill(os.getpid(), 9)", "os._exit(0)"])
def test_server_does_not_outlive_a_killed_parent(action):
    proc = subprocess.run([sys.executable, "-c", _ORPHAN.format(action=action)],
                          capture_output=True, text=True, timeout=60)
    pid = int(proc.stdout.split()[0])
    assert gone(pid, timeout=5.0), f"server {pid} still runs after its parent died"


class ChildOutput:
    """A child process's stdout lines, read by a thread (select() and Python's buffered
    readline do not mix)."""

    def __init__(self, proc):
        import queue
        import threading

        self.proc, self.lines, self._queue = proc, [], queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self):
        for line in self.proc.stdout:
            self._queue.put(line)
        self._queue.put(None)

    def until(self, text: str, timeout: float = 60.0) -> None:
        import queue

        deadline = time.monotonic() + timeout
        while not any(text in line for line in self.lines):
            try:
                line = self._queue.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"no {text!r} after {timeout:g} s: {self.lines}") from None
            assert line is not None, f"the child ended before {text!r}: {self.lines}"
            self.lines.append(line)

    def rest(self, timeout: float = 30.0) -> str:
        self.proc.wait(timeout)
        while True:
            line = self._queue.get(timeout=timeout)
            if line is None:
                return "".join(self.lines)
            self.lines.append(line)


_LIVE = """
import wbik
from wbik.viz import live
robot = wbik.load_robot("ur5")
qs = [robot.q0 + 0.5 * k / 100 for k in range(101)]  # 0.5 s of 5 ms ticks
def echo(msg):
    print(msg, flush=True)
print("done", live(robot, qs, 0.005, wait=120, settle=0.2, hold={hold}, echo=echo),
      flush=True)
"""


def start_live(hold: bool):
    return subprocess.Popen([sys.executable, "-c", _LIVE.format(hold=hold)],
                            stdout=subprocess.PIPE, text=True)


def url_port(url: str) -> int:
    return int(url.rsplit(":", 1)[1].split("/")[0])


def interrupt(output: ChildOutput) -> str:
    """Ctrl-C the child; its whole output. It is killed if it does not end by itself."""
    proc = output.proc
    try:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        return output.rest()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_ctrl_c_during_live_leaves_no_server():
    proc = start_live(hold=False)
    output = ChildOutput(proc)
    try:
        output.until("waiting for a browser")
        url = next(line for line in output.lines if "viewer at" in line).split()[-1]
    finally:
        out = interrupt(output)
    assert proc.returncode == 0 and "done False" in out, out
    with pytest.raises(OSError):  # nobody serves the viewer's port any more
        socket.create_connection(("127.0.0.1", url_port(url)), timeout=1).close()


# ---- in Chromium ------------------------------------------------------------------------------
def test_recorded_html_replays_offline(browser, panda, tmp_path):
    setup = wbik.config.load_setup(CONFIGS / "panda_reach.yaml", duration=1.0)
    rec = wbik.loop.run(setup.solver, setup.configuration, setup.dt, setup.duration)
    assert len(rec.q) == 201
    path = record_html(setup.robot, rec.q, rec.dt, tmp_path / "panda.html",
                       targets=targets_of(setup.tasks))
    html = path.read_text()
    assert html.count("<html") == 1 and "MeshCat.Viewer" in html  # the viewer is inlined
    assert "<script src" not in html  # no external script
    assert "fetch(\"http" not in html  # the scene comes from data: URLs only

    browser.open(path)  # file://
    n = browser.wait_meshes(setup.robot.visual_model.ngeoms)
    assert n == setup.robot.visual_model.ngeoms
    assert browser.wait_animation() == pytest.approx(1.0)
    keys = browser.run("return viewer.animator.actions.map(a => a._clip.tracks[0].times.length)")
    assert set(keys) == {31}  # 1 s at 30 fps, not one key per 5 ms tick
    browser.set_visible(["Grid"], False)

    shots = {}
    for t in (0.0, 1.0):
        browser.seek(t)
        shots[t] = browser.screenshot(tmp_path / f"panda_{t:.1f}.png")
        check_robot_drawn(browser, shots[t])
    moved = changed(pixels(shots[0.0]), pixels(shots[1.0])).sum()
    assert moved > 2000, f"the robot barely moved between t = 0 and 1 s ({moved} pixels)"

    # seeking is repeatable: the same time gives the same picture
    browser.seek(0.0)
    again = browser.screenshot(tmp_path / "panda_0.0_again.png")
    assert changed(pixels(again), pixels(shots[0.0])).sum() < 50


def test_moving_targets_are_animated(browser, tmp_path):
    setup = wbik.config.load_setup(CONFIGS / "panda_circle.yaml", duration=1.0)
    log = TargetLog(setup.tasks)
    rec = wbik.loop.run_setup(setup, log)
    series = log.series()
    assert len(series["hand"]) == len(rec.q) == 201
    path = record_html(setup.robot, rec.q, rec.dt, tmp_path / "circle.html", targets=series)
    browser.open(path)
    browser.wait_meshes(setup.robot.visual_model.ngeoms)
    browser.wait_animation()
    for t, i in ((0.0, 0), (0.5, 100), (1.0, 200)):
        browser.seek(t)
        shown = browser.run("return viewer.scene_tree.find(['meshcat', 'targets', 'hand'])"
                            ".object.position.toArray();")
        assert np.allclose(shown, series["hand"][i].translation, atol=1e-5), (t, shown)


def test_live_viewer_in_browser_then_closed(browser, panda, tmp_path):
    viewer = Viewer(panda)
    try:
        pid = viewer.server_pid
        assert viewer.url.startswith("http://127.0.0.1:")
        viewer.display(panda.posture("elbow_high"))
        viewer.show_target("goal", pin.SE3(np.eye(3), np.array([0.5, 0.2, 0.4])))
        viewer.show_target("point", [0.4, -0.2, 0.5])
        viewer.show_obstacle("table", {"type": "box", "size": [0.6, 0.8, 0.02]},
                             [0.6, 0.0, -0.01])
        viewer.show_grid(False)
        viewer.frame()
        addresses = listening_addresses(pid)
        assert addresses, "the server listens on nothing"
        assert all(is_loopback(ip) for ip, _ in addresses), addresses
        web_port = int(viewer.url.rsplit(":", 1)[1].split("/")[0])
        assert ("127.0.0.1", web_port) in addresses

        assert viewer.clients() == 0
        browser.open(viewer.url)
        assert browser.wait_meshes(panda.visual_model.ngeoms) == panda.visual_model.ngeoms
        assert viewer.clients() == 1
        assert browser.mesh_count(["meshcat", "targets"]) == 5  # 3 bars + origin, 1 sphere
        shot = browser.screenshot(tmp_path / "live.png")
        check_robot_drawn(browser, shot)

        # a display reaches the open page
        before = pixels(shot)
        viewer.display(panda.posture("ready"))
        time.sleep(0.5)
        after = pixels(browser.screenshot(tmp_path / "live_ready.png"))
        assert changed(before, after).sum() > 2000
    finally:
        viewer.close()
    assert viewer.closed and gone(pid), "the server process is still there"
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", web_port), timeout=1).close()
    browser.open("about:blank")


def test_live_plays_to_the_page_then_holds_a_replay(browser):
    proc = start_live(hold=True)
    output = ChildOutput(proc)
    try:
        output.until("waiting for a browser")
        url = next(line for line in output.lines if "viewer at" in line).split()[-1]
        browser.open(url)
        browser.wait_meshes(7)
        output.until("Ctrl-C to close")  # played, replay loaded
        assert any("played 0.5 s of run in" in line for line in output.lines), output.lines
        assert browser.wait_animation() == pytest.approx(0.5)
    finally:
        out = interrupt(output)
    assert proc.returncode == 0 and "done True" in out, out
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", url_port(url)), timeout=1).close()
    browser.open("about:blank")
