"""Converged-IK benchmark, TRAC-IK style: wbik against Pink and PlaCo on the same targets.

For each robot (ur5, panda, kinova, talos's left arm): N random configurations inside the
joint limits (fixed seed), their end-effector poses as targets, each solved from the start
posture. Success = position error < 1e-5 m, orientation error < 1e-4 rad, inside the limits,
within 5 ms wall time (restarts allowed). Prints success rate, median and mean time per solve.

    .venv/bin/python scripts/bench_ik.py                 # 1000 targets, wbik + Pink + PlaCo
    .venv/bin/python scripts/bench_ik.py -n 200 --robots panda ur5 --no-placo
    .venv/bin/python scripts/bench_ik.py --rounds 3      # the sides alternate between rounds
    .venv/bin/python scripts/bench_ik.py --numerical --python-path   # both of wbik's paths

The sides run one after the other per robot, on exactly the same targets (PlaCo, which needs
pin 3.8, in its own venv given by --placo-python, reading the targets from an .npz).
"""

from __future__ import annotations

import argparse
import functools
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

import ik_scenarios as sc
import wbik
from kernel_paths import kernel_switch
from peers import add_placo_options, placo_python

HERE = Path(__file__).resolve().parent


def wbik_side(name: str, poses: np.ndarray, analytic: bool = True) -> dict:
    """Solve every target with one IKSolver (set up once, as a robot program would); with
    ``analytic``, seeded by the closed form where the chain has one."""
    spec = sc.IK_ROBOTS[name]
    full = sc.load_full(name)
    locked = sc.locked_joints(name, full.model)
    robot = wbik.load_robot({"example_robot_data": spec.robot, "locked_joints": locked or None})
    model, q_start = sc.build_model(name)
    assert model.nq == robot.nq and list(model.names) == list(robot.model.names)
    task = wbik.FrameTask(robot, spec.frame)
    solver = wbik.IKSolver(robot, [task], position_tolerance=sc.SUCCESS_POS,
                           orientation_tolerance=sc.SUCCESS_ROT, time_budget=sc.BUDGET_S,
                           analytic=analytic)
    data, fid = model.createData(), model.getFrameId(spec.frame)
    ok, times, iterations, stalled, paths = [], [], [], 0, {}
    clock, cpu_clock = time.perf_counter, time.thread_time
    for T in poses:
        task.set_target(pin.SE3(T))
        start, cpu_start = clock(), cpu_clock()
        result = solver.solve(q_start)
        elapsed, cpu = clock() - start, cpu_clock() - cpu_start
        success = sc.is_success(model, data, fid, T, result.q) and elapsed <= sc.BUDGET_S
        ok.append(success)
        times.append(elapsed)
        iterations.append(result.iterations)
        paths[result.path or "none"] = paths.get(result.path or "none", 0) + 1
        # A failure during which this thread was off the CPU for over 1 ms: the machine (this
        # VM is descheduled for up to ~15 ms at times), not the solver, spent the budget.
        stalled += not success and elapsed - cpu > 1e-3
    out = sc.summarize(ok, times)
    out["median_iterations"] = float(np.median(iterations))
    out["failures_off_cpu"] = stalled
    out["paths"] = paths
    return out


def _on_python_path(name: str, poses: np.ndarray, analytic: bool) -> dict:
    with kernel_switch(False):
        return wbik_side(name, poses, analytic)


def pink_side(name: str, poses: np.ndarray) -> dict:
    sys.path.insert(0, str(HERE))
    from peers.pink_ik import run

    return run(name, poses)


def placo_side(python: str, name: str, poses: np.ndarray, qs: np.ndarray) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{name}.npz"
        sc.save_targets(path, name, poses, qs)
        out = subprocess.run([python, str(HERE / "peers" / "placo_ik.py"), name, "--targets",
                              str(path), "--json"], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def row(label: str, rounds: list[dict]) -> str:
    """One side's figures, per round (" / " between rounds)."""
    def each(key, fmt):
        return " / ".join(format(r[key], fmt) for r in rounds)

    extra = f", {each('median_iterations', '.0f')} iterations" \
        if "median_iterations" in rounds[0] else ""
    if "paths" in rounds[0]:
        extra += ", converged by " + " / ".join(
            ", ".join(f"{k} {v}" for k, v in sorted(r["paths"].items())) for r in rounds)
    off_cpu = sum(r.get("failures_off_cpu", 0) for r in rounds)
    if off_cpu:
        extra += f" ({off_cpu} failures off the CPU > 1 ms)"
    return (f"  {label:<6} success {each('success_rate', '6.2f')} %   median "
            f"{each('median_ms', '6.3f')} ms   mean {each('mean_ms', '6.3f')} ms{extra}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("-n", type=int, default=sc.N_TARGETS, help="targets per robot")
    parser.add_argument("--seed", type=int, default=sc.SEED)
    parser.add_argument("--rounds", type=int, default=1,
                        help="rounds per robot, the sides' order alternating between rounds")
    parser.add_argument("--robots", nargs="+", default=list(sc.IK_ROBOTS),
                        choices=list(sc.IK_ROBOTS))
    parser.add_argument("--no-pink", action="store_true")
    parser.add_argument("--numerical", action="store_true",
                        help="also run wbik without the closed-form seeds (wbik-num)")
    parser.add_argument("--python-path", action="store_true",
                        help="also run wbik on its Python path (compiled kernel off)")
    add_placo_options(parser)
    args = parser.parse_args()
    placo_exe = placo_python(args)
    use_placo = placo_exe is not None
    for i, name in enumerate(args.robots):
        poses, qs = sc.make_targets(name, args.n, args.seed)
        sides = {"wbik": lambda: wbik_side(name, poses)}
        if args.numerical:
            sides["wbik-num"] = lambda: wbik_side(name, poses, analytic=False)
        if args.python_path:  # the same on wbik's Python path (compiled kernel off)
            for label, analytic in [("wbik", True), ("wbik-num", False)][:1 + args.numerical]:
                sides[f"{label}-python"] = functools.partial(_on_python_path, name, poses,
                                                             analytic)
        if not args.no_pink:
            sides["pink"] = lambda: pink_side(name, poses)
        if use_placo:
            sides["placo"] = lambda: placo_side(placo_exe, name, poses, qs)
        results = {label: [] for label in sides}
        for k in range(args.rounds):  # the machine drifts: alternate which side goes first
            for label in (list(sides) if (i + k) % 2 == 0 else list(reversed(sides))):
                results[label].append(sides[label]())
        print(f"{name} ({args.n} targets, frame {sc.IK_ROBOTS[name].frame}, "
              f"{args.rounds} round{'s' * (args.rounds > 1)})", flush=True)
        for label in sides:
            print(row(label, results[label]), flush=True)
        for peer in [label for label in sides if label != "wbik"]:
            ratios = [w["median_ms"] / p["median_ms"] for w, p in zip(results["wbik"],
                                                                      results[peer])]
            print(f"  median ratio wbik / {peer}: "
                  f"{' / '.join(f'{r:.2f}' for r in ratios)}", flush=True)

if __name__ == "__main__":
    main()
