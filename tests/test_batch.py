"""Batch IK and reachability maps: the same arrays bit for bit on every engine (this
process, a process pool, a local Ray on loopback only, gone after the run); an interrupted
run resumed gives the uninterrupted run's arrays; the command line and its outputs."""

from __future__ import annotations

import ipaddress
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner

import wbik
from wbik.cli import main
from wbik.reach import BatchInterrupted, batch_ik
from wbik.reach.batch import pose_row
from wbik.reach.maps import grid_targets, load_map, orientations, parse_range, reach_map
from wbik.reach.pictures import plot_slices
from wbik.reach.store import read_arrays

ROOT = Path(__file__).resolve().parents[1]
# 5 x 5 x 5 positions x 2 orientations: reachable and unreachable targets (restarts drawn)
GRID = ("-0.9:0.9:0.45", "-0.9:0.9:0.45", "0.1:0.5:0.1")


def same_rows(a, b):
    ra, rb = a.rows(), b.rows()
    assert ra.keys() == rb.keys()
    for key in ra:
        assert ra[key].dtype == rb[key].dtype, key
        assert np.array_equal(ra[key], rb[key]), key


def processes() -> dict[int, tuple[int, str, str]]:
    """pid -> (parent pid, name, state) of every process (Linux /proc)."""
    out = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            name = stat[stat.index("(") + 1:stat.rindex(")")]
            state, ppid = stat[stat.rindex(")") + 2:].split()[:2]
            out[int(entry)] = (int(ppid), name, state)
    return out


def descendants(pid: int) -> dict[int, str]:
    """The processes below pid: pid -> name (zombies left out)."""
    table, out, todo = processes(), {}, [pid]
    while todo:
        parent = todo.pop()
        for child, (ppid, name, state) in table.items():
            if ppid == parent and child not in out:
                if state != "Z":
                    out[child] = name
                todo.append(child)
    return out


def listening(pids) -> list[tuple[str, str]]:
    """(process name, address) of every TCP socket the processes listen on."""
    inodes = {}
    for pid, name in pids.items():
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
                if link.startswith("socket:["):
                    inodes[link[8:-1]] = name
        except OSError:
            continue
    out = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            cols = line.split()
            if cols[3] == "0A" and cols[9] in inodes:  # LISTEN
                raw = bytes.fromhex(cols[1].split(":")[0])
                raw = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
                out.append((inodes[cols[9]], str(ipaddress.ip_address(raw))))
    return out


def loopback(address: str) -> bool:
    ip = ipaddress.ip_address(address)
    return ip.is_loopback or (ip.version == 6 and ip.ipv4_mapped is not None
                              and ip.ipv4_mapped.is_loopback)


def test_serial_pool_and_ray_give_the_same_arrays_bit_for_bit(robots):
    pytest.importorskip("ray")
    robot = robots("ur5")
    rows, _ = grid_targets(tuple(parse_range(g) for g in GRID), 2)
    options = dict(chunk_size=16, seed=7)
    serial = batch_ik(robot, "tool0", rows, engine="serial", **options)
    assert 0.2 < serial.reachable_fraction < 0.9  # both kinds of target
    assert serial.restarts.sum() > 0 and (serial.seeded_by >= 0).any()
    pool = batch_ik(robot, "tool0", rows, engine="pool", workers=2, **options)
    assert pool.engine == "pool" and pool.workers == 2
    same_rows(serial, pool)

    before = set(descendants(os.getpid()))
    seen, sockets = {}, []

    def look(done, total):  # while Ray is up: its processes and what they listen on
        started = {p: n for p, n in descendants(os.getpid()).items() if p not in before}
        seen.update(started)
        sockets.extend(listening(started))

    ray_result = batch_ik(robot, "tool0", rows, engine="ray", workers=2, progress=look,
                          **options)
    assert ray_result.engine == "ray" and ray_result.workers == 2
    same_rows(serial, ray_result)
    assert {"raylet", "gcs_server"} <= set(seen.values()), seen
    assert sockets and all(loopback(ip) for _, ip in sockets), sockets
    deadline = time.monotonic() + 20
    while set(seen) & set(descendants(os.getpid())) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not set(seen) & set(descendants(os.getpid())), seen
    import ray

    assert not ray.is_initialized()
    # without neighbours, or with another seed: other arrays (the options are used)
    other = batch_ik(robot, "tool0", rows, engine="serial", chunk_size=16, seed=8)
    assert not np.array_equal(other.q, serial.q)


def test_interrupted_run_resumed_gives_the_uninterrupted_arrays(robots, tmp_path):
    robot = robots("ur5")
    rows, _ = grid_targets(tuple(parse_range(g) for g in GRID), 2)
    whole = batch_ik(robot, "tool0", rows, engine="serial", chunk_size=8)
    out = tmp_path / "map.npz"
    calls = []

    def interrupt(done, total):  # a real SIGINT to this process after three chunks
        calls.append(done)
        if len(calls) == 3:
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(BatchInterrupted) as info:
        batch_ik(robot, "tool0", rows, workers=2, chunk_size=8, out=out, progress=interrupt)
    stopped = info.value
    assert 3 <= stopped.done < stopped.chunks and stopped.partial == tmp_path / "map.npz.partial"
    assert not out.exists()
    manifest = json.loads((stopped.partial / "manifest.json").read_text())
    assert sum(s["chunks"] for s in manifest["segments"]) == stopped.done
    with pytest.raises(wbik.WbikError, match="--resume"):  # its work is not thrown away
        batch_ik(robot, "tool0", rows, workers=2, chunk_size=8, out=out)
    with pytest.raises(wbik.WbikError, match="different run.*chunk_size 8 there, 9 now"):
        batch_ik(robot, "tool0", rows, workers=2, chunk_size=9, out=out, resume=True)
    solved = []
    resumed = batch_ik(robot, "tool0", rows, workers=2, chunk_size=8, out=out, resume=True,
                       progress=lambda done, total: solved.append(done))
    assert resumed.chunks_resumed == stopped.done
    assert len(solved) == stopped.chunks - stopped.done  # the finished chunks not again
    assert solved[0] > stopped.targets_done - 1
    same_rows(whole, resumed)
    arrays, meta = read_arrays(out)
    for key, value in whole.rows().items():
        assert np.array_equal(arrays[key], value), key
    assert meta["robot"] == "ur5" and meta["q_columns"] == robot.joint_names
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.npz"]  # partial removed


def test_results_are_solutions_with_their_manipulability(robots):
    robot = robots("ur5")
    rng = np.random.default_rng(3)
    qs = [robot.random_configuration(rng) for _ in range(12)]
    data = robot.model.createData()
    fid = robot.frame_id("tool0")
    poses = []
    for q in qs:
        pin.framesForwardKinematics(robot.model, data, q)
        poses.append(data.oMf[fid].copy())
    poses.append(pin.SE3(np.eye(3), np.array([3.0, 0, 0])))  # out of reach
    result = batch_ik(robot, "tool0", poses, engine="serial", chunk_size=5)
    assert result.converged.tolist() == [True] * 12 + [False]
    assert result.target_columns == [f"tool0.{c}" for c in ("x", "y", "z", "qw", "qx", "qy",
                                                              "qz")]
    assert result.residual_columns == ["tool0/position_error", "tool0/orientation_error"]
    assert (result.residuals[:12, 0] <= 1e-6).all() and (result.residuals[:12, 1] <= 1e-5).all()
    for k in range(12):
        pin.computeJointJacobians(robot.model, data, result.q[k])
        pin.updateFramePlacements(robot.model, data)
        assert np.allclose(data.oMf[fid].homogeneous, poses[k].homogeneous, atol=1e-5)
        J = pin.getFrameJacobian(robot.model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        assert result.manipulability[k] == pytest.approx(np.sqrt(np.linalg.det(J @ J.T)),
                                                         rel=1e-9)
    assert result.path[12] == 0 and result.restarts[12] == 3  # counted, not timed
    seeded = np.flatnonzero(result.seeded_by >= 0)  # a neighbour in the same chunk, before
    assert all(result.seeded_by[i] < i and result.seeded_by[i] // 5 == i // 5 for i in seeded)
    # positions only, and tasks given as a list (their own targets left alone)
    task = wbik.PositionTask(robot, "tool0")
    target = task.target.copy()
    positions = np.array([pose_row(T)[:3] for T in poses[:4]])
    by_frame = batch_ik(robot, "tool0", positions, engine="serial")
    by_task = batch_ik(robot, [task], positions, engine="serial")
    same_rows(by_frame, by_task)
    assert by_frame.converged.all() and np.array_equal(task.target, target)
    with pytest.raises(wbik.WbikError, match="rows of 7 numbers"):
        batch_ik(robot, "tool0", np.zeros((3, 5)), engine="serial")
    with pytest.raises(wbik.WbikError, match="FrameTask, PositionTask and OrientationTask"):
        batch_ik(robot, [wbik.ComTask(robot)], positions, engine="serial")
    with pytest.raises(wbik.WbikError, match="quaternion"):
        batch_ik(robot, "tool0", np.zeros((2, 7)), engine="serial")


def test_orientations_and_grids():
    Q = orientations(6)
    assert np.allclose(np.linalg.norm(Q, axis=1), 1.0)
    z = np.array([pin.Quaternion(*q).toRotationMatrix()[:, 2] for q in Q])
    assert np.allclose(z[0], [0, 0, -1]) and np.allclose(z[-1], [0, 0, 1])
    assert len({tuple(np.round(v, 6)) for v in z}) == 6
    assert np.allclose(pin.Quaternion(*orientations(1)[0]).toRotationMatrix()[:, 2], [0, 0, -1])
    assert parse_range("-0.2:0.2:0.1").tolist() == pytest.approx([-0.2, -0.1, 0.0, 0.1, 0.2])
    assert parse_range("0.3").tolist() == [0.3]
    rows, q = grid_targets((np.array([0.0, 1.0]), np.array([2.0]), np.array([3.0, 4.0])), 3)
    assert rows.shape == (12, 7) and np.array_equal(rows[3, :3], [0.0, 2.0, 4.0])
    for bad in ("1:0:0.1", "0:1:0", "a:b:c", "0:1"):
        with pytest.raises(wbik.WbikError, match="grid x"):
            parse_range(bad)


def test_reach_map_fraction_per_position(robots):
    m = reach_map(robots("ur5"), "tool0", grid=GRID, orientation_count=2, engine="serial")
    assert m.reachability.shape == (5, 5, 5)
    per = m.batch.converged.reshape(-1, 2).mean(axis=1)
    assert np.array_equal(m.reachability.ravel(), per)
    # 0.45 m from the base: reached; 1.27 m: not; right above the base: not
    assert m.reachability[1, 1, 0] == 1.0 and m.reachability[0, 0, 0] == 0.0
    assert m.reachability[2, 2, 0] == 0.0
    s = m.summary()
    assert s["positions"] == 125 and s["orientations"] == 2
    assert s["positions_reached"] == int((per > 0).sum())


def reach_doc_yaml() -> str:
    text = (ROOT / "docs" / "reach.md").read_text()
    return re.search(r"```yaml\n(# reach_ur5.yaml\n.*?)```", text, re.S).group(1)


def test_cli_reach_from_the_documented_yaml_writes_every_output(tmp_path):
    (tmp_path / "reach_ur5.yaml").write_text(reach_doc_yaml())
    runner = CliRunner()
    res = runner.invoke(main, ["reach", str(tmp_path / "reach_ur5.yaml"), "--grid",
                               *GRID, "--plot", str(tmp_path / "slices.png"), "--record",
                               str(tmp_path / "map.html"), "--workers", "1"])
    assert res.exit_code == 0, res.output
    s = json.loads((tmp_path / "summary.json").read_text())  # summary: from the YAML
    assert s["targets"] == 250 and s["engine"] == "serial" and s["orientations"] == 2
    assert f"{s['converged']} reached" in res.output and "targets/s" in res.output
    arrays, meta = read_arrays(tmp_path / "map.npz")
    assert arrays["reachability"].shape == (5, 5, 5) and meta["frame"] == "tool0"
    assert arrays["q"].shape == (250, 6) and arrays["orientations"].shape == (2, 4)
    png = (tmp_path / "slices.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) < 200_000
    m = load_map(tmp_path / "map.npz")  # read back, sliced the other way
    assert np.array_equal(m.reachability, arrays["reachability"]) and len(m.batch) == 250
    plot_slices(m, tmp_path / "y.png", axis="y")
    assert (tmp_path / "y.png").read_bytes()[:4] == b"\x89PNG"
    html = (tmp_path / "map.html").read_text()
    assert "<html" in html.lower() and len(html) > 100_000
    # poses from a file: the same targets give the same rows
    rows = arrays["targets"]
    np.savetxt(tmp_path / "poses.csv", rows, delimiter=",", header="x,y,z,qw,qx,qy,qz")
    res = runner.invoke(main, ["reach", "ur5", "--frame", "tool0", "--poses",
                               str(tmp_path / "poses.csv"), "--out", str(tmp_path / "p.npz"),
                               "--workers", "1", "--quiet"])
    assert res.exit_code == 0, res.output
    again, _ = read_arrays(tmp_path / "p.npz")
    assert np.array_equal(again["q"], arrays["q"]) and "reachability" not in again


def test_cli_reach_parquet(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    res = CliRunner().invoke(main, ["reach", "ur5", "--frame", "tool0", "--grid", *GRID,
                                    "--out", str(tmp_path / "m.parquet"), "--workers", "1"])
    assert res.exit_code == 0, res.output
    table = pq.read_table(tmp_path / "m.parquet")
    assert table.num_rows == 125 and "q.shoulder_pan_joint" in table.column_names
    meta = json.loads(table.schema.metadata[b"wbik"])
    assert np.array(meta["arrays"]["reachability"]).shape == (5, 5, 5)


@pytest.mark.parametrize("args, message", [
    (["--grid", "0:1:0", "0", "0"], "grid x: '0:1:0' needs X1 >= X0 and a step DX > 0"),
    (["--grid", "0", "0", "0", "--poses", "p.csv"], "not both"),
    (["--grid", "0", "0", "0", "--out", "m.csv"], "must end in .npz or .parquet"),
    (["--grid", "0", "0", "0", "--plot", "m.jpg"], "--plot m.jpg: the file name must end"),
    (["--grid", "0", "0", "0", "--out", "no/m.npz"], "the folder no does not exist"),
    (["--grid", "0", "0", "0", "--engine", "pool", "--address", "auto"], "--engine ray"),
    (["--poses", "missing.csv"], "no such file"),
    (["--grid", "0", "0", "0", "--frame", "tool9"], "unknown frame 'tool9'"),
])
def test_cli_reach_user_errors_exit_2(tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "p.csv").write_text("0 0 0\n")
    if "--out" not in args:
        args = [*args, "--out", "m.npz"]
    res = CliRunner().invoke(main, ["reach", "ur5", "--frame", "tool0", *args])
    assert res.exit_code == 2, res.output
    assert message in res.output and "Traceback" not in res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.csv"]


def test_cli_reach_unreachable_ray_cluster_is_a_user_error(tmp_path):
    pytest.importorskip("ray")
    import socket

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    res = CliRunner().invoke(main, ["reach", "ur5", "--frame", "tool0", "--grid", "0", "0",
                                    "0.3", "--out", str(tmp_path / "m.npz"), "--address",
                                    f"127.0.0.1:{port}"])
    assert res.exit_code == 2, res.output
    assert f"cannot reach the Ray cluster at 127.0.0.1:{port}" in res.output


def test_cli_reach_yaml_errors_name_the_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: ur5\nframe: tool0\ngrid: [0, 0, 0]\norientation: 3\n")
    res = CliRunner().invoke(main, ["reach", str(bad)])
    assert res.exit_code == 2 and f"{bad}:4: orientation: unknown key" in res.output
    bad.write_text("robot: ur5\nframe: tool0\ngrid: [0, '1:0:1', 0]\nout: m.npz\n")
    res = CliRunner().invoke(main, ["reach", str(bad)])
    assert res.exit_code == 2 and f"{bad}:3: grid[1]: grid y" in res.output


def test_cli_sigint_keeps_the_partial_output_and_resume_completes_it(robots, tmp_path):
    """A real Ctrl-C to ``wbik reach`` on a pool of 2: exit 130, the finished chunks kept;
    --resume completes the run with the arrays of an uninterrupted one."""
    grid = ("-0.9:0.9:0.15", "-0.9:0.9:0.15", "0.1:0.5:0.4")
    args = [sys.executable, "-m", "wbik", "reach", "ur5", "--frame", "tool0", "--grid", *grid,
            "--orientations", "2", "--out", "map.npz", "--chunk-size", "20", "--workers", "2"]
    proc = subprocess.Popen(args, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    manifest = tmp_path / "map.npz.partial" / "manifest.json"
    deadline = time.monotonic() + 60
    while not manifest.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "--resume" in stderr and "not written: map.npz" in stderr
    kept = int(re.search(r"interrupted; (\d+) of 34 chunks", stderr).group(1))
    assert 1 <= kept < 34 and not (tmp_path / "map.npz").exists()
    res = subprocess.run(args + ["--resume"], cwd=tmp_path, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    assert f"{kept} chunks from the partial output" in res.stdout
    arrays, _ = read_arrays(tmp_path / "map.npz")
    whole = reach_map(robots("ur5"), "tool0", grid=grid, orientation_count=2, chunk_size=20,
                      engine="serial")
    for key, value in whole.batch.rows().items():
        assert np.array_equal(arrays[key], value), key
    assert np.array_equal(arrays["reachability"], whole.reachability)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.npz"]
