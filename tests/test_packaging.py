"""The wheel carries the registry and the example configs (not only the checkout does)."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_wheel_contains_robots_and_configs(tmp_path):
    # (the pure-Python wheel: the kernel's build is not what this checks, and takes a minute)
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                          str(tmp_path), "-Ccmake.define.WBIK_KERNEL=OFF",
                          f"-Cbuild-dir={tmp_path / 'build'}", str(ROOT)],
                         capture_output=True, text=True, timeout=300)
    if res.returncode != 0 and "Could not find a version" in res.stderr:
        pytest.skip("no package index reachable to fetch the build backend")
    assert res.returncode == 0, res.stderr
    (wheel,) = tmp_path.glob("wbik-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for folder in ("robots", "configs"):
        expected = {f"wbik/_data/{folder}/{p.name}" for p in (ROOT / folder).iterdir()}
        assert expected <= names, expected - names
    assert "wbik/cli.py" in names
