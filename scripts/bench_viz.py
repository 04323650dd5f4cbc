"""What visualisation costs: per display, per control tick, per start, per HTML replay.

    .venv/bin/python scripts/bench_viz.py [--robots ur5 panda talos] [--frames 200]
                                          [--browser] [--html]

For each robot: the start-up of a viewer (server process + meshes sent), the time of one
``display(q)`` (one Meshcat message per geometry object), the share of real time that a 30 fps
replay spends displaying, and the amortised cost per 5 ms control tick (a display covers
1 / (30 x 0.005) = 6.7 ticks). ``--browser`` repeats the display timing with a headless
Chromium page connected (the server then forwards each message to it); ``--html`` also times
``record_html`` of a 2 s run and gives the file's size.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import wbik
from wbik.viz import Viewer, record_html


def configurations(robot, n: int, seed: int = 0) -> list[np.ndarray]:
    """A smooth path of n configurations around the default posture."""
    rng = np.random.default_rng(seed)
    q0 = robot.q0
    amp = np.zeros(robot.nq)
    amp[robot.limited_q] = 0.2
    phase = rng.uniform(0, 2 * np.pi, robot.nq)
    qs = []
    for k in range(n):
        q = q0 + amp * np.sin(2 * np.pi * k / n + phase)
        if robot.limited_q.size:
            q[robot.limited_q] = np.clip(q[robot.limited_q], robot.lower, robot.upper)
        qs.append(q)
    return qs


def time_displays(viewer: Viewer, qs) -> list[float]:
    for q in qs[:10]:  # warm up
        viewer.display(q)
    out = []
    for q in qs:
        t = time.perf_counter()
        viewer.display(q)
        out.append(time.perf_counter() - t)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["ur5", "panda", "talos"])
    ap.add_argument("--frames", type=int, default=200, help="displays timed per robot")
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--dt", type=float, default=0.005)
    ap.add_argument("--browser", action="store_true",
                    help="also time with a headless Chromium page connected")
    ap.add_argument("--html", action="store_true", help="also time record_html (2 s run)")
    args = ap.parse_args(argv)
    ticks_per_display = 1.0 / (args.fps * args.dt)

    print(f"display rate {args.fps:g} fps, dt {args.dt * 1e3:g} ms: one display per "
          f"{ticks_per_display:.2f} ticks")
    header = (f"{'robot':<8} {'geoms':>5} {'start s':>8} {'display ms':>11} {'p90 ms':>7} "
              f"{'busy %':>7} {'per tick ms':>12}  note")
    print(header)
    for name in args.robots:
        robot = wbik.load_robot(name)
        qs = configurations(robot, args.frames)
        ngeoms = robot.visual_model.ngeoms if robot.visual_model is not None else 0
        t = time.perf_counter()
        viewer = Viewer(robot)
        start = time.perf_counter() - t
        rows = []
        try:
            rows.append(("no page", time_displays(viewer, qs)))
            if args.browser:
                from wbik.viz.browser import Browser, missing

                reason = missing()
                if reason:
                    print(f"  (--browser skipped: {reason})", file=sys.stderr)
                else:
                    with Browser((800, 600)) as browser:
                        browser.open(viewer.url)
                        browser.wait_meshes(ngeoms)
                        rows.append(("page open", time_displays(viewer, qs)))
            played = configurations(robot, int(round(1.0 / args.dt)) + 1)
            t = time.perf_counter()
            shown = viewer.animate(played, args.dt, fps=args.fps)
            wall = time.perf_counter() - t
        finally:
            viewer.close()
        for note, times in rows:
            ms = statistics.median(times) * 1e3
            p90 = float(np.percentile(times, 90)) * 1e3
            busy = ms * args.fps / 10.0  # % of each second spent displaying
            print(f"{name:<8} {ngeoms:>5} {start:>8.2f} {ms:>11.2f} {p90:>7.2f} {busy:>6.1f}% "
                  f"{ms / ticks_per_display:>12.3f}  {note}")
        print(f"{'':<8} animate(1 s run at speed 1): {wall:.3f} s wall, {shown} displays")
        if args.html:
            with tempfile.TemporaryDirectory() as tmp:
                run = configurations(robot, int(round(2.0 / args.dt)) + 1)
                t = time.perf_counter()
                path = record_html(robot, run, args.dt, Path(tmp) / f"{name}.html",
                                   fps=args.fps)
                took = time.perf_counter() - t
                size = path.stat().st_size / 1e6
            print(f"{'':<8} record_html(2 s run): {took:.2f} s, {size:.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
