"""Closed-form IK per call through wbik's API: ``analytic_ik(robot, frame, locked).solve(T)``.

For UR5, UR10 and the panda with joint 7 locked (at 0.3 rad): N random configurations inside
the limits give N reachable targets; each call returns every solution inside the limits,
sorted by distance to the reference. Prints the median and p90 per call (us), the mean
number of solutions, and the largest pose error of any solution (checked with plain
Pinocchio, untimed), on the compiled kernel and on the Python path, interleaved by rounds.

    .venv/bin/python scripts/bench_analytic.py [-n 1000] [--rounds 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

import wbik
from kernel_paths import kernel_switch

ARMS = {"ur5": ("ur5", "tool0", None), "ur10": ("ur10", "tool0", None),
        "panda": ("panda", "panda_hand", {"panda_joint7": 0.3})}


def targets(robot, frame: str, locked: dict | None, n: int, seed: int) -> list[pin.SE3]:
    model, data = robot.model, robot.model.createData()
    rng, fid, out = np.random.default_rng(seed), model.getFrameId(frame), []
    for _ in range(n):
        q = robot.random_configuration(rng)
        for name, value in (locked or {}).items():
            q[model.idx_qs[model.getJointId(name)]] = value
        pin.framesForwardKinematics(model, data, q)
        out.append(data.oMf[fid].copy())
    return out


def run(robot, frame, locked, poses, compiled: bool) -> dict:
    with kernel_switch(compiled):
        ik = wbik.analytic_ik(robot, frame, locked)
    ik.solve(poses[0])  # (first-call costs out of the timing)
    times, results = np.empty(len(poses)), []
    clock = time.perf_counter
    for i, T in enumerate(poses):
        start = clock()
        result = ik.solve(T)
        times[i] = clock() - start
        results.append(result.solutions)
    model, data, fid = robot.model, robot.model.createData(), robot.model.getFrameId(frame)
    worst, found = 0.0, 0
    for T, solutions in zip(poses, results):
        found += bool(len(solutions))
        for q in solutions:
            pin.framesForwardKinematics(model, data, q)
            worst = max(worst, float(np.max(np.abs(pin.log6(T.actInv(data.oMf[fid])).vector))))
    return {"median": 1e6 * float(np.median(times)), "p90": 1e6 * float(np.percentile(times, 90)),
            "solutions": float(np.mean([len(s) for s in results])), "found": found,
            "worst": worst}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    for name, (source, frame, locked) in ARMS.items():
        robot = wbik.load_robot(source)
        poses = targets(robot, frame, locked, args.n, args.seed)
        print(f"{name} ({frame}{', locked ' + str(locked) if locked else ''}), {args.n} targets")
        for r in range(args.rounds):
            for compiled in ((True, False) if r % 2 == 0 else (False, True)):
                f = run(robot, frame, locked, poses, compiled)
                label = "kernel" if compiled else "python"
                print(f"  round {r} {label:<6}  median {f['median']:6.1f} us  p90 "
                      f"{f['p90']:6.1f} us  solutions {f['solutions']:.2f}  reached "
                      f"{f['found']}/{args.n}  worst pose error {f['worst']:.1e}")


if __name__ == "__main__":
    main()
