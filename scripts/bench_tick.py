"""Per-tick benchmark: wbik against Pink (same process) and PlaCo (its own venv), interleaved.

The scenarios are those of BENCHMARKS.md (see tick_scenarios.py). One tick = move the targets,
update kinematics, build and solve the QP, integrate. Each round runs wbik and the peer one
after the other (order alternating); figures are medians / p99 over all rounds' ticks, and the
ratio wbik / peer of the medians (per round and pooled) is what to read on a noisy machine.

    .venv/bin/python scripts/bench_tick.py                       # all scenarios, Pink + PlaCo
    .venv/bin/python scripts/bench_tick.py --scenarios talos --rounds 5 --backend proxsuite
    .venv/bin/python scripts/bench_tick.py --no-placo            # when PlaCo's venv is absent

PlaCo needs pin 3.8, so its side runs in a second venv given by --placo-python (default
../placo-venv/bin/python beside the checkout; see BENCHMARKS.md for how to make it).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

import wbik
from peers import add_placo_options, placo_python
import tick_scenarios as ts

HERE = Path(__file__).resolve().parent


class WbikTick:
    """A scenario set up in wbik through the Python API, stepped one tick at a time."""

    def __init__(self, scenario_name: str, backend: str = "daqp", solver: str = "weighted"):
        sc = self.scenario = ts.SCENARIOS[scenario_name]
        robot = self.robot = wbik.load_robot(sc.robot, locked_joints=list(sc.locked_joints))
        self.q_start = ts.start_configuration(sc, robot.model, robot.postures["default"])
        self.conf = wbik.Configuration(robot, self.q_start)
        w = lambda cost: cost**2  # Pink's cost enters squared; wbik's weight as is  # noqa: E731
        # Hierarchical levels: feet and CoM, then the moving frames, then the posture.
        hand_level = 1 if sc.fixed else 0
        self.moving = [(wbik.FrameTask(robot, f, w(ts.HAND_COST), w(ts.HAND_COST),
                                       priority=hand_level), s) for f, s in sc.moving]
        feet = [wbik.FrameTask(robot, f, w(ts.FOOT_COST), w(ts.FOOT_COST)) for f in sc.fixed]
        com = [wbik.ComTask(robot, w(ts.COM_COST))] if sc.com else []
        tasks = [t for t, _ in self.moving] + feet + com + [
            wbik.PostureTask(robot, w(ts.POSTURE_COST), priority=hand_level + 1)]
        limits = [wbik.ConfigurationLimit(robot)]
        if sc.velocity_limits:
            limits.append(wbik.VelocityLimit(robot))
        self.tasks = tasks
        solver_class = {"weighted": wbik.WeightedSolver,
                        "hierarchical": wbik.HierarchicalSolver}[solver]
        self.solver = solver_class(wbik.Stack(robot.nv, tasks, limits), backend)
        self.reset()

    def reset(self) -> None:
        self.conf.update(self.q_start)
        for t in self.tasks:
            t.set_target_from_configuration(self.conf)
        self.start_poses = [t.target.copy() for t, _ in self.moving]

    def tick(self, k: int) -> float:
        """Run tick k; the mean position error (m) of the moving frames after it."""
        t = k * ts.DT
        errors = 0.0
        for (task, sign), pose0 in zip(self.moving, self.start_poses):
            task.set_target(pin.SE3(pose0.rotation, ts.moving_target(pose0.translation, sign, t)))
        conf = self.conf
        conf.integrate(self.solver.solve(conf, ts.DT))
        for task, _ in self.moving:
            errors += np.linalg.norm(conf.frame_pose(task.frame_id).translation
                                     - task.target.translation)
        return errors / len(self.moving)


def time_ticks(bench, ticks: int, warmup: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-tick seconds and tracking errors (m) of `ticks` ticks after `warmup` untimed ones."""
    bench.reset()
    for k in range(warmup):
        bench.tick(k)
    times, errors = np.empty(ticks), np.empty(ticks)
    clock = time.perf_counter
    for i in range(ticks):
        start = clock()
        errors[i] = bench.tick(warmup + i)
        times[i] = clock() - start
    if isinstance(bench, WbikTick) and bench.solver.failures:
        print(f"  warning: {bench.solver.failures} failed solves", file=sys.stderr)
    return times, errors


def figures(times, errors) -> dict:
    return {"median_us": 1e6 * float(np.median(times)),
            "p99_us": 1e6 * float(np.percentile(times, 99)),
            "err_mean_mm": 1e3 * float(np.mean(errors)),
            "err_max_mm": 1e3 * float(np.max(errors))}


def placo_round(python: str, scenario: str, ticks: int, warmup: int) -> dict:
    out = subprocess.run([python, str(HERE / "peers" / "placo_tick.py"), scenario, "--ticks",
                          str(ticks), "--warmup", str(warmup), "--json"],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def line(label: str, f: dict) -> str:
    return (f"  {label:<22} median {f['median_us']:7.1f} us  p99 {f['p99_us']:7.1f} us  "
            f"tracking {f['err_mean_mm']:.4f} / {f['err_max_mm']:.4f} mm (mean / max)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenarios", nargs="+", default=list(ts.SCENARIOS),
                        choices=list(ts.SCENARIOS))
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--ticks", type=int, default=ts.TIMED_TICKS)
    parser.add_argument("--warmup", type=int, default=ts.WARMUP_TICKS)
    parser.add_argument("--backend", nargs="+", default=["daqp", "proxsuite"],
                        help="wbik QP back ends to measure (the first is compared to peers)")
    parser.add_argument("--pink-solver", default="daqp")
    parser.add_argument("--no-pink", action="store_true")
    parser.add_argument("--hierarchical", action="store_true",
                        help="also time the hierarchical solver (levels: feet and CoM, "
                             "moving frames, posture) and its ratio to the weighted one")
    add_placo_options(parser)
    args = parser.parse_args()

    placo_exe = placo_python(args)
    use_placo = placo_exe is not None
    if not args.no_pink:
        sys.path.insert(0, str(HERE))
        from peers.pink_tick import PinkTick

    for name in args.scenarios:
        benches = {f"wbik+{b}": WbikTick(name, b) for b in args.backend}
        if args.hierarchical:
            benches["wbik-hierarchical"] = WbikTick(name, args.backend[0], "hierarchical")
        if not args.no_pink:
            benches[f"pink+{args.pink_solver}"] = PinkTick(name, args.pink_solver)
        pooled = {k: ([], []) for k in benches}
        placo, ratios = [], {k: [] for k in benches if not k.startswith(f"wbik+{args.backend[0]}")}
        if use_placo:
            ratios["placo"] = []
        main_key = f"wbik+{args.backend[0]}"
        for r in range(args.rounds):
            order = list(benches) if r % 2 == 0 else list(reversed(benches))
            medians = {}
            for key in order:
                times, errors = time_ticks(benches[key], args.ticks, args.warmup)
                pooled[key][0].append(times)
                pooled[key][1].append(errors)
                medians[key] = np.median(times)
            if use_placo:  # alternate with a fresh wbik round so both see the same machine
                p = placo_round(placo_exe, name, args.ticks, args.warmup)
                placo.append(p)
                times, errors = time_ticks(benches[main_key], args.ticks, args.warmup)
                pooled[main_key][0].append(times)
                pooled[main_key][1].append(errors)
                ratios["placo"].append(np.median(times) * 1e6 / p["median_us"])
            for key in ratios:
                if key != "placo":
                    ratios[key].append(medians[main_key] / medians[key])
        robot = benches[main_key].robot
        print(f"\n{name} (nv {robot.nv}), {args.rounds} rounds x {args.ticks} ticks")
        stats = {k: figures(np.concatenate(t), np.concatenate(e)) for k, (t, e) in pooled.items()}
        for key, f in stats.items():
            print(line(key, f))
        if placo:
            print(line("placo", {"median_us": float(np.median([p["median_us"] for p in placo])),
                                 "p99_us": float(np.median([p["p99_us"] for p in placo])),
                                 "err_mean_mm": placo[0]["err_mean_mm"],
                                 "err_max_mm": placo[0]["err_max_mm"]}))
        for key, values in ratios.items():
            if key == "wbik-hierarchical":  # the cost of strict priorities: hier / weighted
                label, values = f"{key} / {main_key}", [1 / v for v in values]
            else:
                label = f"{main_key} / {key}"
            print(f"  ratio {label:<36} {np.median(values):.3f} "
                  f"(rounds: {', '.join(f'{v:.3f}' for v in values)})")


if __name__ == "__main__":
    main()
