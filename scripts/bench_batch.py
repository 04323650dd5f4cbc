"""Batch IK on all cores: `wbik reach` with --workers 1, --workers 2 and --engine ray.

Runs the same reachability map (by default 20,000 UR5 targets: a 25 x 25 x 8 grid of
positions times 4 orientations) as real `wbik reach` commands, interleaved over --rounds
rounds, and prints each run's figures from its --summary (start-up, solving time, solve
rate) and the wall time of the whole command, then the medians and the ratios:
--workers 2 over --workers 1 (solving, and the whole command), Ray over the pool (solving,
once started; Ray's start-up apart). It also checks that every run wrote the same arrays,
bit for bit.

    .venv/bin/python scripts/bench_batch.py                  # ur5, 20,000 targets, 3 rounds
    .venv/bin/python scripts/bench_batch.py --no-ray --rounds 5
    .venv/bin/python scripts/bench_batch.py --robot panda --frame panda_hand

The machine should be otherwise idle: on 2 cores anything else running takes from the
--workers 2 runs first. Each run waits (up to --wait s) until the machine is idle (under
10 % busy over 2 s), and prints how many cores other processes kept busy while it ran (all
the machine's busy time from /proc/stat, less the CPU time of the command and its children;
for Ray runs this includes Ray's own daemons and agents, which are not children the command
waits for: about 1 core on average over such a run, mostly while Ray starts).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

GRID = ("-0.9:0.9:0.075", "-0.9:0.9:0.075", "-0.2:0.85:0.15")  # 25 x 25 x 8


def busy_seconds() -> float:
    """CPU seconds the whole machine has been busy (all cores, from /proc/stat)."""
    fields = [int(v) for v in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
    idle = fields[3] + fields[4]  # idle, iowait
    return (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def wait_idle(limit: float) -> float:
    """Wait until the machine is under 10 % busy over 2 s (at most ``limit`` s); returns the
    busy fraction of the last 2 s."""
    cores = os.cpu_count() or 1
    deadline = time.monotonic() + limit
    while True:
        b0, t0 = busy_seconds(), time.monotonic()
        time.sleep(2.0)
        busy = (busy_seconds() - b0) / (time.monotonic() - t0) / cores
        if busy < 0.10 or time.monotonic() > deadline:
            return busy


def run(args: list[str], folder: Path, name: str, wait: float) -> dict:
    out, summary = folder / f"{name}.npz", folder / f"{name}.json"
    for p in (out, summary):
        p.unlink(missing_ok=True)
    cmd = [sys.executable, "-m", "wbik", "reach", *args, "--out", str(out), "--summary",
           str(summary), "--quiet"]
    idle_before = wait_idle(wait)
    mine0, busy0 = os.times(), busy_seconds()
    t0 = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    mine1, busy1 = os.times(), busy_seconds()
    if res.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({res.returncode}):\n{res.stderr}")
    ours = (mine1.children_user + mine1.children_system) - (mine0.children_user
                                                             + mine0.children_system)
    s = json.loads(summary.read_text())
    s["wall"], s["busy_before"] = wall, idle_before
    s["others"] = max(0.0, (busy1 - busy0) - ours) / wall  # cores kept busy by others
    s["arrays"] = out
    return s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="ur5")
    ap.add_argument("--frame", default="tool0")
    ap.add_argument("--grid", nargs=3, default=GRID, metavar="X0:X1:DX")
    ap.add_argument("--orientations", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--no-ray", action="store_true", help="Only the pool (no Ray runs).")
    ap.add_argument("--wait", type=float, default=300.0,
                    help="Wait up to this long (s) for an idle machine before each run.")
    a = ap.parse_args()
    base = [a.robot, "--frame", a.frame, "--grid", *a.grid, "--orientations",
            str(a.orientations)]
    configs = {"workers 1": ["--workers", "1"], "workers 2": ["--workers", "2"]}
    if not a.no_ray:
        configs["ray 2"] = ["--engine", "ray", "--workers", "2"]
    print("commands:")
    for name, extra in configs.items():
        print(f"  {name:<10} wbik reach {' '.join(base + extra)} --out OUT.npz --summary S.json")
    results: dict[str, list[dict]] = {name: [] for name in configs}
    reference = None
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp:
        folder = Path(tmp)
        for r in range(a.rounds):
            for name, extra in configs.items():
                s = run(base + extra, folder, name.replace(" ", "_"), a.wait)
                with np.load(s.pop("arrays")) as data:
                    arrays = {k: data[k] for k in data.files if k != "meta"}
                if reference is None:
                    reference = arrays
                same = all(np.array_equal(arrays[k], reference[k]) for k in reference)
                results[name].append(s)
                print(f"round {r + 1} {name:<10} {s['targets']} targets, "
                      f"{100 * s['reachable_fraction']:.1f} % reached; start-up "
                      f"{s['startup_seconds']:.2f} s, solving {s['solve_seconds']:.2f} s "
                      f"({s['solve_rate']:.0f} targets/s), shutdown "
                      f"{s['shutdown_seconds']:.2f} s, command {s['wall']:.2f} s; "
                      f"others kept {s['others']:.2f} cores busy; "
                      f"arrays {'identical' if same else 'DIFFERENT'}", flush=True)
                if not same:
                    sys.exit("the arrays differ between engines")

    def med(name, key):
        return statistics.median(s[key] for s in results[name])

    print("medians:")
    for name in configs:
        print(f"  {name:<10} start-up {med(name, 'startup_seconds'):.2f} s, solving "
              f"{med(name, 'solve_seconds'):.2f} s ({med(name, 'solve_rate'):.0f} targets/s), "
              f"shutdown {med(name, 'shutdown_seconds'):.2f} s, command {med(name, 'wall'):.2f} s")
    one, two = "workers 1", "workers 2"
    speedup = med(one, "solve_seconds") / med(two, "solve_seconds")
    print(f"--workers 2 over --workers 1: solving {speedup:.2f}x, "
          f"whole command {med(one, 'wall') / med(two, 'wall'):.2f}x")
    if "ray 2" in configs:
        ratio = med("ray 2", "solve_seconds") / med(two, "solve_seconds")
        print(f"Ray over the pool (2 each), solving once started: {ratio:.3f} "
              f"({100 * (ratio - 1):+.1f} %); Ray's start-up "
              f"{med('ray 2', 'startup_seconds'):.2f} s (ray.init and the actors ready) and "
              f"shutdown {med('ray 2', 'shutdown_seconds'):.2f} s; the pool's "
              f"{med(two, 'startup_seconds'):.2f} s and {med(two, 'shutdown_seconds'):.2f} s")


if __name__ == "__main__":
    main()
