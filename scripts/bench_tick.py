"""Per-tick benchmark: wbik against Pink (same process) and PlaCo (its own venv), interleaved.

The scenarios are those of BENCHMARKS.md (see tick_scenarios.py). One tick = move the targets
(the moving frames' positions, each side through its own API), update kinematics, build and
solve the QP, integrate: timed by the same loop on every side (tick_scenarios.time_ticks); the
tracking error is measured after each tick, untimed. Each round runs wbik and the peer one
after the other (order alternating); figures are medians / p99 over all rounds' ticks, and the
ratio wbik / peer of the medians (per round and pooled) is what to read on a noisy machine.

    .venv/bin/python scripts/bench_tick.py                       # all scenarios, Pink + PlaCo
    .venv/bin/python scripts/bench_tick.py --scenarios talos --rounds 5 --backend proxsuite
    .venv/bin/python scripts/bench_tick.py --no-placo            # when PlaCo's venv is absent
    .venv/bin/python scripts/bench_tick.py --collisions          # collision scenarios vs Pink
    .venv/bin/python scripts/bench_tick.py --collisions --every-candidate --no-pink
        # ... and the kernel without temporal coherence (Coal on every candidate)
    .venv/bin/python scripts/bench_tick.py talos_self --collisions --period 0.01 --no-pink
        # ... a tick every 10 ms, as a control loop runs them (not back to back)

    .venv/bin/python scripts/bench_tick.py talos talos_contacts  # hard contacts vs weighted feet
    .venv/bin/python scripts/bench_tick.py --python-path         # compiled kernel vs Python path

A scenario with a ``baseline`` (talos_contacts: the soles as hard surface contacts plus the
support polygon, against talos's weighted feet) runs interleaved with it when both are asked
for, and its ratio to it is printed (wbik's and PlaCo's; Pink has no hard contacts and sits
it out). Every scenario with fixed feet is checked after each tick, untimed, with plain
Pinocchio on example-robot-data's model: the soles' drift from their start poses and the
CoM's distance inside the polygon of their footprints.

PlaCo needs pin 3.8, so its side runs in a second venv given by --placo-python (default
../placo-venv/bin/python beside the checkout, i.e. /work/placo-venv; see BENCHMARKS.md for
how to make it).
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
from kernel_paths import kernel_switch
from peers import add_placo_options, placo_python
import tick_scenarios as ts

HERE = Path(__file__).resolve().parent


class WbikTick:
    """A scenario set up in wbik through the Python API, stepped one tick at a time."""

    def __init__(self, scenario_name: str, backend: str = "daqp", solver: str = "weighted",
                 compiled: bool = True):
        """compiled=False: on wbik's Python path (its compiled kernel switched off)."""
        with kernel_switch(compiled):
            self._setup(scenario_name, backend, solver)

    def _setup(self, scenario_name: str, backend: str, solver: str) -> None:
        sc = self.scenario = ts.SCENARIOS[scenario_name]
        robot = self.robot = wbik.load_robot(sc.robot, locked_joints=list(sc.locked_joints))
        self.q_start = ts.start_configuration(sc, robot.model, robot.postures["default"])
        self.conf = wbik.Configuration(robot, self.q_start)
        w = lambda cost: cost**2  # Pink's cost enters squared; wbik's weight as is  # noqa: E731
        # Hierarchical levels: feet and CoM, then the moving frames, then the posture.
        hand_level = 1 if sc.fixed else 0
        self.moving = [(wbik.FrameTask(robot, f, w(ts.HAND_COST), w(ts.HAND_COST),
                                       priority=hand_level), s) for f, s in sc.moving]
        # The feet: weighted frame tasks, or (sc.contacts) hard surface contacts.
        feet = [] if sc.contacts else [wbik.FrameTask(robot, f, w(ts.FOOT_COST), w(ts.FOOT_COST))
                                       for f in sc.fixed]
        self.contacts = [wbik.Contact(robot, f, "surface") for f in sc.fixed] if sc.contacts \
            else []
        com = [wbik.ComTask(robot, w(ts.COM_COST))] if sc.com else []
        tasks = [t for t, _ in self.moving] + feet + com + [
            wbik.PostureTask(robot, w(ts.POSTURE_COST), priority=hand_level + 1)]
        constraints = [wbik.ConfigurationLimit(robot)]
        if sc.velocity_limits:
            constraints.append(wbik.VelocityLimit(robot))
        constraints += self.contacts
        self.polygon = None
        if sc.support_margin is not None:
            self.polygon = wbik.SupportPolygon(self.contacts, margin=sc.support_margin)
            constraints.append(self.polygon)
        self.tasks = tasks
        solver_class = {"weighted": wbik.WeightedSolver,
                        "hierarchical": wbik.HierarchicalSolver}[solver]
        self.solver = solver_class(wbik.Stack(robot.nv, tasks, constraints), backend)
        self.check = self._feet_check(sc) if sc.fixed else None
        self.relaxed_ticks = 0
        self.reset()

    def _feet_check(self, sc) -> ts.FeetCheck | None:
        """The feet and CoM checked on example-robot-data's model with plain Pinocchio."""
        import example_robot_data

        plain = example_robot_data.load(sc.robot)
        if list(plain.model.names) != list(self.robot.model.names):
            print(f"  ({sc.name}: no feet check, wbik's model differs from "
                  "example-robot-data's)", file=sys.stderr)
            return None
        return ts.FeetCheck(plain.model, sc.fixed,
                            [ts.footprint(plain.model, plain.collision_model, f)
                             for f in sc.fixed])

    def reset(self) -> None:
        self.conf.update(self.q_start)
        for t in self.tasks:
            t.set_target_from_configuration(self.conf)
        for c in self.contacts:  # held again where the start puts them (at the next rows)
            c.update(0.0)
            c.release()
        self.start_poses = [t.target.copy() for t, _ in self.moving]
        self.relaxed_ticks = 0
        if self.check is not None:
            self.check.reset(self.q_start)

    def tick(self, k: int) -> None:
        """Run tick k: the moving frames' target positions (their orientations kept), then
        one step."""
        t = k * ts.DT
        self.targets = []
        for (task, sign), pose0 in zip(self.moving, self.start_poses):
            target = ts.moving_target(pose0.translation, sign, t)
            task.set_target_position(target)
            self.targets.append(target)
        for c in self.contacts:  # as the loop does: phases set to the tick's end time
            c.update(t)
        self.solver.step(self.conf, ts.DT)  # solve, then integrate
        self.relaxed_ticks += bool(self.solver.report.relaxed)

    def error(self) -> float:
        """The mean position error (m) of the moving frames after the last tick."""
        oMf = self.conf.data.oMf
        return ts.mean_distance([oMf[task.frame_id].translation for task, _ in self.moving],
                                self.targets)

    def after_tick(self) -> None:
        """The untimed check after a tick (feet drift, CoM inside the support)."""
        if self.check is not None:
            self.check(self.conf.q)


def time_ticks(bench, ticks: int, warmup: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-tick seconds and tracking errors (m) of `ticks` ticks after `warmup` untimed ones
    (the error measured after each tick, untimed: ts.time_ticks)."""
    times, errors = ts.time_ticks(bench, ticks, warmup)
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


# ---- --collisions: collision avoidance per tick (scenarios in collision_scenarios.py) -------
# A tick whose step the collision check shortened below this fraction barely moves the robot:
# counted apart, since a run of them is a robot held still, not the motion the scenario asks for
STALLED_FRACTION = 0.01


class WbikCollisionTick:
    """A collision scenario in wbik; collisions=False: the same stack without the rows."""

    def __init__(self, scenario_name: str, backend: str = "daqp", collisions: bool = True,
                 coherent: bool = True, threads: int | None = None):
        """coherent=False: the kernel's narrow phase runs Coal on every candidate; threads:
        the scene's (None: its default)."""
        import collision_scenarios as cs

        self.cs = cs
        sc = self.scenario = cs.SCENARIOS[scenario_name]
        self.dt = sc.dt
        robot = self.robot = wbik.load_robot(sc.robot, locked_joints=list(sc.locked_joints))
        model, _, self.q_start = cs.load_model(sc)
        assert list(model.names) == list(robot.model.names), "wbik and Pink models differ"
        self.conf = wbik.Configuration(robot, self.q_start)
        obstacles = [wbik.Obstacle(o["name"], o["type"],
                                   pin.SE3(np.eye(3), np.asarray(o["position"], float)),
                                   **{k: o[k] for k in ("size", "radius", "length", "normal")
                                      if k in o})
                     for o in sc.obstacles]
        self.scene = wbik.CollisionScene(robot, obstacles, self_collision=sc.self_collision,
                                         safety_distance=cs.SAFETY_DISTANCE,
                                         influence_distance=cs.INFLUENCE_DISTANCE,
                                         threads=threads)
        scene = self.scene
        if not coherent and scene._compiled is not None:  # (the scene's own narrow phase)
            scene._compiled = wbik.kernel.compiled.CollisionNarrow(
                scene.model, scene.geometry, scene.geometry_data, scene._joint_a.tolist(),
                scene._joint_b.tolist(), broad=scene._broad, unbounded=scene._unbounded,
                coherent=False, threads=scene.threads)
        self.hands = [(wbik.FrameTask(robot, h.frame, h.position_weight, h.orientation_weight,
                                      gain=h.gain), h) for h in sc.hands]
        tasks = [t for t, _ in self.hands]
        tasks += [wbik.FrameTask(robot, f, sc.foot_weight, sc.foot_weight) for f in sc.feet]
        if sc.com_weight:
            tasks.append(wbik.ComTask(robot, sc.com_weight))
        tasks.append(wbik.PostureTask(robot, sc.posture_weight))
        self.tasks = tasks
        constraints = [wbik.ConfigurationLimit(robot), wbik.VelocityLimit(robot)]
        if collisions:
            constraints.append(wbik.CollisionAvoidance(self.scene, cs.COLLISION_GAIN))
        self.solver = wbik.WeightedSolver(wbik.Stack(robot.nv, tasks, constraints), backend)
        self.relaxed_ticks = self.shortened_ticks = self.stalled_ticks = 0
        self.reset()

    @property
    def q(self) -> np.ndarray:
        return self.conf.q

    def reset(self) -> None:
        self.conf.update(self.q_start)
        for t in self.tasks:
            t.set_target_from_configuration(self.conf)
        self.start = [t.target.copy() for t, _ in self.hands]

    def tick(self, k: int) -> None:
        """Run tick k: the hands' target positions (their orientations kept), one step."""
        t = k * self.dt
        self.targets = []
        for (task, hand), pose0 in zip(self.hands, self.start):
            target = self.cs.hand_target(pose0.translation, hand, t)
            task.set_target_position(target)
            self.targets.append(target)
        self.solver.step(self.conf, self.dt)  # solve, then integrate
        report = self.solver.report
        self.relaxed_ticks += bool(report.relaxed)
        fraction = getattr(report, "step_fraction", 1.0)
        self.shortened_ticks += fraction < 1.0
        self.stalled_ticks += fraction < STALLED_FRACTION

    def error(self) -> float:
        """The mean position error (m) of the hands after the last tick."""
        oMf = self.conf.data.oMf
        return ts.mean_distance([oMf[task.frame_id].translation for task, _ in self.hands],
                                self.targets)


def time_ticks_checked(bench, ticks: int, warmup: int, checker, period: float = 0.0) -> tuple:
    """time_ticks, plus the minimum pair distance at each tick's q (checker, over the q's
    kept, after the timed loop: a check over every pair between ticks would evict the
    tick's data from the caches and let the scene's worker thread fall asleep, as a
    control loop's other work may, which --period times). period > 0: each timed tick
    starts `period` seconds after the last, as in a control loop (the wait untimed); 0:
    back to back."""
    bench.reset()
    for k in range(warmup):
        bench.tick(k)
    times, errors, dmin = np.empty(ticks), np.empty(ticks), np.empty(ticks)
    qs = np.empty((ticks, len(bench.q)))
    clock = time.perf_counter
    start = clock()
    for i in range(ticks):
        if period > 0:
            time.sleep(max(0.0, start + period - clock()))
        start = clock()
        bench.tick(warmup + i)
        times[i] = clock() - start
        errors[i] = bench.error()  # (untimed, as in ts.time_ticks)
        qs[i] = bench.q
    pair = None
    for i, q in enumerate(qs):
        dmin[i], name = checker.min_distance(q)
        if dmin[i] <= dmin[:i + 1].min():
            pair = name
    return times, errors, dmin, pair


class _Timed:
    """Wraps a callable and accumulates its wall time."""

    def __init__(self, fn):
        self.fn, self.total, self.calls = fn, 0.0, 0

    def __call__(self, *args, **kwargs):
        start = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.total += time.perf_counter() - start
            self.calls += 1


class _TimedBroadPhase:
    """Proxy for the scene's broad-phase manager timing update + collide."""

    def __init__(self, broad):
        self.broad = broad
        self.update, self.collide = _Timed(broad.update), _Timed(broad.collide)

    @property
    def total(self):
        return self.update.total + self.collide.total


def cost_split(name: str, backend: str, ticks: int, warmup: int) -> dict:
    """Per-tick mean us of the parts of a wbik tick with collisions: on the kernel path,
    from the kernel's own clocks over its one call per tick (StackKernel.seconds,
    CollisionNarrow.seconds; the scenarios' obstacles stand still, so every tick is one
    call); on the Python path, from wrappers (~1 us per wrapped call)."""
    bench = WbikCollisionTick(name, backend)
    scene, stack = bench.scene, bench.solver.stack
    bench.reset()
    for k in range(warmup):
        bench.tick(k)
    if stack._collisions is None:
        return _python_cost_split(bench, ticks, warmup)
    kernel, narrow = stack._kernel, scene._compiled
    tick0, narrow0 = kernel.seconds, narrow.seconds
    damper = stack._collisions._compiled
    solved0 = damper.solved_again
    counts = []
    # (the pair counts read before scene.last: reading it computes the deferred pairs)
    total = _run_ticks(bench, ticks, warmup, lambda: counts.append(
        (narrow.candidates, narrow.skipped, narrow.tested, damper.deferred, narrow.at_risk,
         len(scene.last))))
    tick = [b - a for a, b in zip(tick0, kernel.seconds)]
    phases = [b - a for a, b in zip(narrow0, narrow.seconds)]
    us = lambda s: 1e6 * s / ticks  # noqa: E731
    candidates, skipped, tested, deferred, at_risk, found = np.mean(counts, axis=0)
    return {
        "tick": us(total),
        "kernel's one call": us(sum(tick)),
        "  placements + broad phase": us(phases[0]),
        "  narrow phase (Coal)": us(phases[1]),
        "  distance rows": us(phases[2]),
        "  build (tasks, H, g, box)": us(tick[1]),
        "  QP (daqp)": us(tick[2]),
        "  step check": us(tick[3]),
        "  integration": us(tick[4]),
        "rest (Python: targets, solver, report)": us(total - sum(tick)),
        "broad-phase candidates per tick": candidates,
        "  left out by coherence": skipped,
        "  left out by Coal's margin test": tested,
        "pairs within d_i per tick (mean)": found,
        "  rows left out (cannot bind the step)": deferred,
        "  ticks solved again (one might)": (damper.solved_again - solved0) / ticks,
        "  step check's pairs beyond the near ones": at_risk,
    }


def _run_ticks(bench, ticks: int, warmup: int, after) -> float:
    """Seconds the ticks after the warm-up took, after() called (untimed) after each."""
    total = 0.0
    for i in range(ticks):
        start = time.perf_counter()
        bench.tick(warmup + i)
        total += time.perf_counter() - start
        after()
    return total


def _python_cost_split(bench, ticks: int, warmup: int) -> dict:
    scene, solver, stack = bench.scene, bench.solver, bench.solver.stack
    avoid = [c for c in stack.constraints if isinstance(c, wbik.CollisionAvoidance)][0]
    scene.distances = _Timed(scene.distances)
    scene._assemble = _Timed(scene._assemble)
    scene._broad = _TimedBroadPhase(scene._broad)
    avoid.rows = _Timed(avoid.rows)
    build = stack.build = _Timed(stack.build)
    one_call = stack.solve_compiled = _Timed(stack.solve_compiled)
    backend = solver.backend  # (general rows go to solve_stacked where the back end has it)
    names = [name for name in ("solve", "solve_stacked") if hasattr(backend, name)]
    qp = [_Timed(getattr(backend, name)) for name in names]
    for name, timed in zip(names, qp):
        setattr(backend, name, timed)
    qp_total, qp_calls = (lambda: sum(t.total for t in qp)), (lambda: sum(t.calls for t in qp))
    step = stack.finish_step = _Timed(stack.finish_step)
    pair_d = scene.pair_distances = _Timed(scene.pair_distances)
    rows_in_d = []

    def count() -> None:
        if scene.last is not None:
            rows_in_d.append(len(scene.last))

    total = _run_ticks(bench, ticks, warmup, count)
    # distances is called by rows (first, computes) and by limit_step (cached)
    d_total = scene.distances.total
    broad = scene._broad.total
    assemble = scene._assemble.total
    us = lambda s: 1e6 * s / ticks  # noqa: E731
    return {
        "tick": us(total),
        "distances (all)": us(d_total),
        # (the kernel's CollisionNarrow.near does the placements and both phases in one call)
        **({} if scene.compiled else {"  broad phase (update+collide)": us(broad)}),
        "  narrow phase + placements" + (" + broad phase" if scene.compiled else ""):
            us(d_total - broad - assemble),
        "  distance Jacobian rows (_assemble)": us(assemble),
        # (distances' cached calls from limit_step are counted in distances: ~1 us)
        "collision rows() beyond distances": us(avoid.rows.total - d_total),
        # the kernel's one call (Stack.solve_compiled) builds and solves; else build, then QP
        "build + QP w/o collision rows": us(build.total + one_call.total
                                            - avoid.rows.total),
        "  one-call ticks (build + QP)": one_call.calls / ticks,
        "QP solve apart (the back end)": us(qp_total()),
        "  QP calls per tick": qp_calls() / ticks,
        "step check (finish_step)": us(step.total),
        "  of which pair_distances": us(pair_d.total),
        "rest (integrate, targets, report)": us(total - build.total - one_call.total
                                                - qp_total() - step.total),
        "pairs within d_i per tick (mean)": float(np.mean(rows_in_d)) if rows_in_d else 0.0,
    }


def run_collisions(args) -> None:
    import collision_scenarios as cs

    names = args.scenarios or list(cs.SCENARIOS)
    for name in names:
        if name not in cs.SCENARIOS:
            sys.exit(f"unknown collision scenario {name!r}; valid: {', '.join(cs.SCENARIOS)}")
    if not args.no_pink:
        from peers.pink_collision import PinkCollisionTick
    backend = args.backend[0]
    for name in names:
        sc = cs.SCENARIOS[name]
        ticks = args.ticks if args.ticks_given else sc.ticks
        benches = {"wbik+coll": WbikCollisionTick(name, backend),
                   "wbik-nocoll": WbikCollisionTick(name, backend, collisions=False)}
        if args.python_path:  # the same on wbik's Python path (compiled kernel off)
            with kernel_switch(False):
                benches["wbik+coll-python"] = WbikCollisionTick(name, backend)
        if args.every_candidate:  # the kernel without temporal coherence
            benches["wbik+coll-every"] = WbikCollisionTick(name, backend, coherent=False)
        if args.one_thread:  # the kernel's Coal queries on the calling thread alone
            benches["wbik+coll-1thread"] = WbikCollisionTick(name, backend, threads=1)
        scene = benches["wbik+coll"].scene
        pairs = scene.pair_names
        n_self = sum(not n.split("/")[1].startswith("obstacle:") for n in pairs)
        checker = cs.PairChecker(sc, pairs)
        if not args.no_pink:
            benches[f"pink-all({len(pairs)})"] = PinkCollisionTick(name, pairs, None,
                                                                   args.pink_solver)
            if args.pink_closest and args.pink_closest < len(pairs):
                benches[f"pink-closest{args.pink_closest}"] = PinkCollisionTick(
                    name, pairs, args.pink_closest, args.pink_solver)
            benches["pink-nocoll"] = PinkCollisionTick(name, pairs, None, args.pink_solver,
                                                       collisions=False)
        pooled = {k: [] for k in benches}
        errs = {k: [] for k in benches}
        dmins = {k: (np.inf, None) for k in benches}
        medians = {k: [] for k in benches}
        for r in range(args.rounds):
            order = list(benches) if r % 2 == 0 else list(reversed(benches))
            for key in order:
                times, errors, dmin, pair = time_ticks_checked(benches[key], ticks,
                                                               args.warmup, checker,
                                                               args.period)
                pooled[key].append(times)
                errs[key].append(errors)
                medians[key].append(np.median(times))
                if dmin.min() < dmins[key][0]:
                    dmins[key] = (float(dmin.min()), pair)
        print(f"\n{name} (robot {sc.robot}, nv {benches['wbik+coll'].robot.nv}, dt {sc.dt}): "
              f"{len(pairs)} pairs ({n_self} self, {len(pairs) - n_self} obstacle), "
              f"{args.rounds} rounds x {ticks} ticks after {args.warmup} warm-up"
              f"{f', one every {1e3 * args.period:g} ms' if args.period > 0 else ''}; backend "
              f"{backend}, Pink solver {args.pink_solver}")
        print(f"  {'side':<18} {'median us':>10} {'p99 us':>9} {'track mm':>9} "
              f"{'min d mm':>9}  closest pair")
        for key in benches:
            t = np.concatenate(pooled[key])
            d, pair = dmins[key]
            print(f"  {key:<18} {1e6 * np.median(t):10.1f} {1e6 * np.percentile(t, 99):9.1f} "
                  f"{1e3 * np.mean(np.concatenate(errs[key])):9.2f} {1e3 * d:9.2f}  {pair}")
        for key, b in benches.items():
            extra = (f"relaxed ticks {b.relaxed_ticks}, shortened steps {b.shortened_ticks} "
                     f"(to under {STALLED_FRACTION:.0%} of the step: {b.stalled_ticks})"
                     if isinstance(b, WbikCollisionTick) else f"failed solves {b.failures}")
            print(f"  {key:<18} ({extra}, over all rounds incl. warm-up)")

        def ratio(a, b):
            v = [x / y for x, y in zip(medians[a], medians[b])]
            print(f"  ratio {a + ' / ' + b:<34} {np.median(v):7.3f}  "
                  f"(rounds: {', '.join(f'{x:.3f}' for x in v)})")

        ratio("wbik+coll", "wbik-nocoll")
        if args.python_path:
            ratio("wbik+coll", "wbik+coll-python")
        if args.every_candidate:
            ratio("wbik+coll", "wbik+coll-every")
        if args.one_thread:
            ratio("wbik+coll-1thread", "wbik-nocoll")
            ratio("wbik+coll", "wbik+coll-1thread")
        for key in benches:
            if key.startswith("pink") and key != "pink-nocoll":
                ratio("wbik+coll", key)
        if "pink-nocoll" in benches:
            for key in benches:
                if key.startswith("pink") and key != "pink-nocoll":
                    ratio(key, "pink-nocoll")
            ratio("wbik-nocoll", "pink-nocoll")
        split = cost_split(name, backend, ticks, args.warmup)
        print("  wbik+coll cost split (instrumented run, mean us per tick):")
        for key, value in split.items():
            if "per tick" in key or key.strip().startswith(("left out", "rows", "ticks")):
                print(f"    {key:<40} {value:8.2f}")
            else:
                print(f"    {key:<40} {value:8.1f}")


def scenario_groups(names: list[str]) -> list[list[str]]:
    """The scenarios in groups run interleaved: one whose ``baseline`` is also asked for
    joins its baseline's group (baseline first), to read its ratio to it round by round."""
    groups: dict[str, list[str]] = {}
    for name in names:
        base = ts.SCENARIOS[name].baseline
        groups.setdefault(base if base in names else name, []).append(name)
    return [sorted(g, key=lambda n: n != root) for root, g in groups.items()]


def run_group(group: list[str], args, placo_exe: str | None, pink_tick) -> None:
    """The tick scenarios of a group, every side of each, interleaved round by round."""
    use_placo = placo_exe is not None
    main_key = f"wbik+{args.backend[0]}"
    benches = {}
    for name in group:
        for b in args.backend:
            benches[name, f"wbik+{b}"] = WbikTick(name, b)
        if args.hierarchical:
            benches[name, "wbik-hierarchical"] = WbikTick(name, args.backend[0], "hierarchical")
        if args.python_path:
            benches[name, "wbik-python"] = WbikTick(name, args.backend[0], compiled=False)
        if pink_tick is not None:
            if ts.SCENARIOS[name].contacts:  # Pink has no equality constraints
                print(f"(Pink skipped on {name}: it has no hard contacts)")
            else:
                benches[name, f"pink+{args.pink_solver}"] = pink_tick(name, args.pink_solver)
    pooled = {k: ([], []) for k in benches}
    checks = {k: [] for k in benches}  # per round: the feet check's figures
    relaxed = {k: 0 for k in benches}
    placo = {name: [] for name in group}
    ratios = {k: [] for k in benches if k[1] != main_key}  # main_key / other side, same scenario
    if use_placo:
        ratios.update({(name, "placo"): [] for name in group})
    cross = {(name, side): [] for name in group[1:] for side in (main_key, "placo")}

    def timed(key):
        bench = benches[key]
        times, errors = time_ticks(bench, args.ticks, args.warmup)
        pooled[key][0].append(times)
        pooled[key][1].append(errors)
        if getattr(bench, "check", None) is not None:
            checks[key].append(bench.check.figures())
        relaxed[key] += getattr(bench, "relaxed_ticks", 0)
        return np.median(times)

    for r in range(args.rounds):
        order = list(benches) if r % 2 == 0 else list(reversed(benches))
        medians = {key: timed(key) for key in order}
        placo_medians = {}
        if use_placo:  # alternate with a fresh wbik round so both see the same machine
            for name in group if r % 2 == 0 else reversed(group):
                p = placo_round(placo_exe, name, args.ticks, args.warmup)
                placo[name].append(p)
                placo_medians[name] = p["median_us"]
                ratios[name, "placo"].append(timed((name, main_key)) * 1e6 / p["median_us"])
        for (name, side), values in ratios.items():
            if side != "placo":
                values.append(medians[name, main_key] / medians[name, side])
        for name in group[1:]:
            cross[name, main_key].append(medians[name, main_key] / medians[group[0], main_key])
            if use_placo:
                cross[name, "placo"].append(placo_medians[name] / placo_medians[group[0]])

    for name in group:
        robot = benches[name, main_key].robot
        print(f"\n{name} (nv {robot.nv}), {args.rounds} rounds x {args.ticks} ticks")
        for (n, key), (t, e) in pooled.items():
            if n == name:
                print(line(key, figures(np.concatenate(t), np.concatenate(e))))
        if placo[name]:
            p = placo[name]
            print(line("placo", {"median_us": float(np.median([x["median_us"] for x in p])),
                                 "p99_us": float(np.median([x["p99_us"] for x in p])),
                                 "err_mean_mm": p[0]["err_mean_mm"],
                                 "err_max_mm": p[0]["err_max_mm"]}))
        for (n, key), values in ratios.items():
            if n != name:
                continue
            if key == "wbik-hierarchical":  # the cost of strict priorities: hier / weighted
                label, values = f"{key} / {main_key}", [1 / v for v in values]
            else:
                label = f"{main_key} / {key}"
            print(f"  ratio {label:<36} {np.median(values):.3f} "
                  f"(rounds: {', '.join(f'{v:.3f}' for v in values)})")
        # The feet, checked with plain Pinocchio after every tick (warm-up and timed; the
        # worst round): wbik's main_key side and PlaCo
        for (n, key), rounds in checks.items():
            if n == name and key == main_key and rounds:
                print(f"  {key:<8} {ts.FeetCheck.line(_worst(rounds))}; relaxed ticks "
                      f"{relaxed[n, key]}")
        if placo[name] and "feet_drift_m" in placo[name][0]:
            print(f"  {'placo':<8} {ts.FeetCheck.line(_worst(placo[name]))}")
        for (n, side), values in cross.items():
            if n == name and values:
                label = f"{side} {name} / {group[0]}"
                print(f"  ratio {label:<36} {np.median(values):.3f} "
                      f"(rounds: {', '.join(f'{v:.3f}' for v in values)})")


def _worst(rounds: list[dict]) -> dict:
    """The feet check's figures, the worst over rounds."""
    out = dict(rounds[0])
    for f in rounds[1:]:
        for k in ("feet_drift_m", "feet_drift_rad", "feet_drift_median_m", "feet_drift_p99_m",
                  "ticks_over_limit"):
            out[k] = max(out[k], f[k])
        out["com_inside_m"] = min(out["com_inside_m"], f["com_inside_m"])
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("names", nargs="*", metavar="scenario",
                        help="tick scenarios, as --scenarios (both may be given)")
    parser.add_argument("--scenarios", nargs="+", default=None,
                        help=f"tick scenarios: {', '.join(ts.SCENARIOS)} (default all); with "
                        "--collisions: talos_self, panda_obstacles")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--ticks", type=int, default=None,
                        help=f"timed ticks per round (default {ts.TIMED_TICKS}; with "
                        "--collisions the scenario's own)")
    parser.add_argument("--warmup", type=int, default=ts.WARMUP_TICKS)
    parser.add_argument("--backend", nargs="+", default=["daqp", "proxsuite"],
                        help="wbik QP back ends to measure (the first is compared to peers)")
    parser.add_argument("--pink-solver", default="daqp")
    parser.add_argument("--no-pink", action="store_true")
    parser.add_argument("--hierarchical", action="store_true",
                        help="also time the hierarchical solver (levels: feet and CoM, "
                             "moving frames, posture) and its ratio to the weighted one")
    parser.add_argument("--collisions", action="store_true",
                        help="collision scenarios (collision_scenarios.py): wbik with / without "
                        "CollisionAvoidance, Pink SelfCollisionBarrier, min pair distances, "
                        "wbik cost split; uses the first --backend")
    parser.add_argument("--pink-closest", type=int, default=20,
                        help="with --collisions: also Pink's barrier over the N closest pairs "
                        "(0: not)")
    parser.add_argument("--python-path", action="store_true",
                        help="also time wbik on its Python path (compiled kernel off) and the "
                        "ratio of the compiled path to it")
    parser.add_argument("--every-candidate", action="store_true",
                        help="with --collisions: also time the compiled kernel without its "
                        "temporal coherence (Coal on every broad-phase candidate)")
    parser.add_argument("--period", type=float, default=0.0, metavar="SECONDS",
                        help="with --collisions: start each timed tick this long after the "
                        "last, as a control loop does (the wait untimed; default 0: back to "
                        "back)")
    parser.add_argument("--one-thread", action="store_true",
                        help="with --collisions: also time the kernel with Coal's queries on "
                        "the calling thread alone (CollisionScene threads=1)")
    add_placo_options(parser)
    args = parser.parse_args()
    args.ticks_given = args.ticks is not None
    if not args.period >= 0:
        parser.error(f"--period must be >= 0 s, got {args.period}")
    if args.period and not args.collisions:
        parser.error("--period paces the collision scenarios: give --collisions too")
    if args.collisions:
        args.scenarios = args.names + (args.scenarios or []) or None
        run_collisions(args)
        return
    if args.ticks is None:
        args.ticks = ts.TIMED_TICKS
    args.scenarios = args.names + (args.scenarios or []) or list(ts.SCENARIOS)
    bad = [n for n in args.scenarios if n not in ts.SCENARIOS]
    if bad:
        parser.error(f"unknown scenario(s) {', '.join(bad)}; valid: {', '.join(ts.SCENARIOS)}")

    placo_exe = placo_python(args)
    pink_tick = None
    if not args.no_pink:
        sys.path.insert(0, str(HERE))
        from peers.pink_tick import PinkTick as pink_tick
    for group in scenario_groups(list(dict.fromkeys(args.scenarios))):
        run_group(group, args, placo_exe, pink_tick)


if __name__ == "__main__":
    main()
