"""Outputs are whole or not at all: an interrupted run (SIGINT) exits 130, says what it kept
and leaves earlier files untouched; an unwritable path is an exit-2 error before the run;
concurrent runs on one path leave one complete file."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from wbik.errors import WbikError
from wbik.files import atomic_path, check_writable
from wbik.resources import data_dir

CONFIG = str(data_dir("configs") / "panda_reach.yaml")


def wbik(*args, **kwargs):
    return subprocess.Popen([sys.executable, "-m", "wbik", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kwargs)


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_sigint_during_the_run_exits_130_and_keeps_the_old_files(tmp_path):
    out, summary, replay = tmp_path / "t.csv", tmp_path / "s.json", tmp_path / "r.html"
    out.write_text("old trajectory\n")
    summary.write_text("old summary\n")
    replay.write_text("old replay\n")
    proc = wbik("run", CONFIG, "--duration", "600", "--out", str(out), "--summary",
                str(summary), "--record", str(replay), "--quiet")
    time.sleep(4.0)  # well into the run (import, load, then ticks)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr and "written: nothing" in stderr and "Traceback" not in stderr
    assert str(out) in stderr  # named as untouched
    assert out.read_text() == "old trajectory\n" and summary.read_text() == "old summary\n"
    assert replay.read_text() == "old replay\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.html", "s.json", "t.csv"]  # no temp


def test_an_interrupted_write_leaves_the_previous_file(tmp_path):
    target = tmp_path / "x.csv"
    target.write_text("previous\n")
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as tmp:
            tmp.write_text("half of a new fi")
            raise KeyboardInterrupt
    assert target.read_text() == "previous\n"
    assert [p.name for p in tmp_path.iterdir()] == ["x.csv"]
    with atomic_path(target) as tmp:
        assert tmp.suffix == ".csv" and tmp.parent == tmp_path
        tmp.write_text("new\n")
    assert target.read_text() == "new\n"
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask  # as open() makes files


@pytest.mark.parametrize("where, message", [
    ("missing/t.csv", "does not exist"),
    ("afile/t.csv", "is not a folder"),
    ("adir", "a folder is in the way"),  # (the CLI's option check says "is a directory")
])
def test_an_unwritable_output_is_refused_before_the_run(tmp_path, where, message):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir.csv").mkdir()
    path = tmp_path / (where if where != "adir" else "adir.csv")
    with pytest.raises(WbikError, match=message):
        check_writable(path)
    start = time.perf_counter()
    proc = wbik("run", CONFIG, "--out", str(path))
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 2 and "Traceback" not in stderr
    assert message in stderr or "is a directory" in stderr
    assert time.perf_counter() - start < 10  # refused before the run, not after it


def test_a_read_only_folder_is_refused_before_the_run(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root writes anywhere")
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        with pytest.raises(WbikError, match="cannot write"):
            check_writable(folder / "t.csv")
    finally:
        folder.chmod(0o755)


def test_two_runs_on_one_out_leave_one_complete_file(tmp_path):
    out = tmp_path / "t.csv"
    procs = [wbik("run", CONFIG, "--duration", "1.0", "--out", str(out), "--quiet")
             for _ in range(2)]
    for p in procs:
        p.communicate(timeout=120)
        assert p.returncode == 0
    data = rows(out)
    assert len(data) == 201 and data[-1]["time"] == "1"
    assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]


def test_summary_written_whole(tmp_path):
    summary = tmp_path / "s.json"
    proc = wbik("run", CONFIG, "--duration", "0.1", "--summary", str(summary), "--quiet")
    proc.communicate(timeout=60)
    assert proc.returncode == 0 and json.loads(summary.read_text())["ticks"] == 20


def test_a_full_device_is_a_clear_error_and_the_previous_file_stays(tmp_path):
    target = tmp_path / "x.csv"
    target.write_text("previous\n")
    with pytest.raises(WbikError, match="cannot write .*No space left on device"):
        with atomic_path(target) as tmp:
            tmp.write_text("partial")
            raise OSError(28, "No space left on device")
    assert target.read_text() == "previous\n"
    assert [p.name for p in tmp_path.iterdir()] == ["x.csv"]
