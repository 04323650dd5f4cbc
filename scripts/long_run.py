"""A long run: a panda hand on a cyclic path for many ticks, in one process.

Prints the RSS (resident memory) before and after, and the cycle's drift: the configuration
at the same phase of the first and of the last lap (a solver that drifts, or leaks, shows it
here). Not a test: it takes minutes.

    .venv/bin/python scripts/long_run.py --ticks 1000000
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np
import pinocchio as pin

import wbik


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ticks", type=int, default=1_000_000)
    args = parser.parse_args()
    robot = wbik.load_robot("panda")
    conf = wbik.Configuration(robot)
    hand = wbik.FrameTask(robot, "panda_hand", 1.0, 1.0)
    posture = wbik.PostureTask(robot, 1e-3)
    for t in (hand, posture):
        t.set_target_from_configuration(conf)
    stack = wbik.Stack(robot.nv, [hand, posture],
                       [wbik.ConfigurationLimit(robot), wbik.VelocityLimit(robot)])
    solver = wbik.WeightedSolver(stack)
    dt, period, radius = 0.005, 2.0, 0.1  # a 10 cm circle every 2 s (400 ticks)
    lap = int(round(period / dt))
    p0, R = hand.target.translation.copy(), hand.target.rotation.copy()
    first = last = None
    rss0, t0 = rss_mb(), time.perf_counter()
    for k in range(1, args.ticks + 1):
        a = 2 * np.pi * k * dt / period
        hand.set_target(pin.SE3(R, p0 + radius * np.array([0.0, np.sin(a), 1 - np.cos(a)])))
        conf.integrate(solver.solve(conf, dt))
        if k % lap == 0:
            if first is None and k >= 5 * lap:  # after the start-up transient
                first = conf.q.copy()
            last = conf.q.copy()
        if k == 10_000:
            rss1 = rss_mb()
    elapsed = time.perf_counter() - t0
    print(f"{args.ticks} ticks in {elapsed:.1f} s ({elapsed / args.ticks * 1e6:.1f} us per tick)")
    print(f"RSS: {rss0:.1f} MB before, {rss1:.1f} MB after 10,000 ticks, {rss_mb():.1f} MB at "
          "the end")
    print(f"cycle drift: |q(lap 5) - q(last lap)| = {np.abs(first - last).max():.3e} rad "
          f"(same phase, {args.ticks // lap - 5} laps apart); solver failures {solver.failures}")


if __name__ == "__main__":
    main()
