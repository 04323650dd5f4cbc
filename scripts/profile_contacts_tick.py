"""Where a wbik tick's time goes: talos (feet as weighted tasks) against talos_contacts (hard
surface contacts plus the support polygon), instrumented part by part.

    .venv/bin/python scripts/profile_contacts_tick.py [--ticks 2000] [--rounds 3] [--cprofile]

Each part is wrapped in a timer (a wrapper adds ~0.3 us per call; the parts nest as
indented: the rows inside build, daqp inside the back end, the back end inside the
constrained solve). Per part: the median over ticks of its time in the tick, then the median
over rounds (rounds alternate the two scenarios); medians of parts do not add up exactly.
Then the pieces are timed standalone on the QP of one tick (the same arrays), all of them
called in turn so that the machine's noise hits each alike: the daqp call with and without
the rows, the Python around it, each constraint's rows and the stacking of them.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_tick as bt  # noqa: E402
import tick_scenarios as ts  # noqa: E402
import wbik.solvers.weighted as weighted  # noqa: E402


class Timed:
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


def instrument(bench) -> dict[str, Timed]:
    """Timers on the parts of bench's solver (instance attributes shadow the methods)."""
    solver, stack = bench.solver, bench.solver.stack
    timers = {}
    solver.solve = timers["solve (whole)"] = Timed(solver.solve)
    stack.build = timers["  Stack.build"] = Timed(stack.build)
    stack.constraint_rows = timers["    constraint_rows"] = Timed(stack.constraint_rows)
    for c in stack.constraints:  # one timer per constraint type (both contacts in one)
        if c.kind in ("equality", "inequality"):
            key = f"      {type(c).__name__}.rows"
            if key in timers:
                c.rows = _share(timers[key], c.rows)
            else:
                c.rows = timers[key] = Timed(c.rows)
    backend = solver.backend
    # (called by solve_constrained when there are rows, else by solve directly)
    backend.solve = timers["    backend.solve (DaqpBackend)"] = Timed(backend.solve)
    backend._solve = timers["      daqp.solve (C call)"] = Timed(backend._solve)
    stack.finish_step = timers["  finish_step"] = Timed(stack.finish_step)
    return timers


ORDER = ["tick (whole: targets, solve, integrate)", "solve (whole)", "  Stack.build",
         "    constraint_rows", "      Contact.rows", "      SupportPolygon.rows",
         "  solve_constrained (elastic.py)", "    backend.solve (DaqpBackend)",
         "      daqp.solve (C call)", "  finish_step"]


def _share(timer: Timed, fn):
    """A second callable counted into an existing timer."""

    def call(*args, **kwargs):
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            timer.total += time.perf_counter() - start
            timer.calls += 1

    return call


def run(name: str, ticks: int, warmup: int) -> tuple[dict[str, float], dict[str, float]]:
    """Per part: the median over ticks of its time in the tick (us), and its calls per tick."""
    bench = bt.WbikTick(name)
    bench.check = None  # untimed anyway; not needed here
    real = weighted.solve_constrained
    timers = instrument(bench)
    timers["  solve_constrained (elastic.py)"] = constrained = Timed(real)
    weighted.solve_constrained = constrained
    per_tick = {k: np.empty(ticks) for k in ["tick (whole: targets, solve, integrate)",
                                               *timers]}
    try:
        bench.reset()
        for k in range(warmup):
            bench.tick(k)
        for t in timers.values():
            t.total, t.calls = 0.0, 0
        clock = time.perf_counter
        for i, k in enumerate(range(warmup, warmup + ticks)):
            before = [t.total for t in timers.values()]
            start = clock()
            bench.tick(k)
            per_tick["tick (whole: targets, solve, integrate)"][i] = clock() - start
            for (key, t), b in zip(timers.items(), before):
                per_tick[key][i] = t.total - b
    finally:
        weighted.solve_constrained = real
    us = {k: 1e6 * float(np.median(v)) for k, v in per_tick.items()}
    calls = {k: t.calls / ticks for k, t in timers.items()}
    return us, calls


def standalone(name: str, repeat: int = 2000) -> dict[str, float]:
    """The constrained path's pieces timed alone on one tick's QP (median us)."""
    from wbik.solvers.elastic import _stacked

    bench = bt.WbikTick(name)
    bench.reset()
    for k in range(120):  # past the start, rows warm
        bench.tick(k)
    stack, backend, conf = bench.solver.stack, bench.solver.backend, bench.conf
    qp = stack.build(conf, ts.DT)
    rows = qp.constraints
    daqp_solve = backend._solve  # (the kernel's call of daqp's C solver, or daqp.solve)
    out, cases = {}, {}

    def clock(label, fn):  # timed below, all cases interleaved call by call
        cases[label] = fn
        out[label] = None

    nv = stack.nv
    box_A, box_sense = np.zeros((0, nv)), np.zeros(nv, dtype=np.intc)
    clock("daqp box only (H, g, lb, ub)",
          lambda: daqp_solve(qp.H, qp.g, box_A, qp.ub, qp.lb, box_sense))
    clock("DaqpBackend.solve box only", lambda: backend.solve(qp.H, qp.g, qp.lb, qp.ub))
    clock("Stack.build (whole)", lambda: stack.build(conf, ts.DT))
    if rows is None:
        _interleaved(cases, out, repeat)
        return out
    C, lo, up, E, f = _stacked(rows, None, None)
    A = np.vstack([C, E])
    upper = np.concatenate([qp.ub, up, f])
    lower = np.concatenate([qp.lb, lo, f])
    sense = np.zeros(nv + len(C) + len(E), dtype=np.intc)
    sense[nv + len(C):] = 5
    clock(f"daqp box + {len(C)} ineq + {len(E)} eq rows",
          lambda: daqp_solve(qp.H, qp.g, A, upper, lower, sense))
    A_e = E
    sense_e = np.zeros(nv + len(E), dtype=np.intc)
    sense_e[nv:] = 5
    up_e, lo_e = np.concatenate([qp.ub, f]), np.concatenate([qp.lb, f])
    clock(f"daqp box + {len(E)} eq rows (no polygon)",
          lambda: daqp_solve(qp.H, qp.g, A_e, up_e, lo_e, sense_e))
    A_i = C
    sense_i = np.zeros(nv + len(C), dtype=np.intc)
    up_i, lo_i = np.concatenate([qp.ub, up]), np.concatenate([qp.lb, lo])
    clock(f"daqp box + {len(C)} ineq rows (no contacts)",
          lambda: daqp_solve(qp.H, qp.g, A_i, up_i, lo_i, sense_i))
    clock("DaqpBackend.solve with rows (incl. vstack / concatenate)",
          lambda: backend.solve(qp.H, qp.g, qp.lb, qp.ub, C, lo, up, E, f))
    clock("_stacked (elastic.py)", lambda: _stacked(rows, None, None))
    clock("np.flatnonzero x2 (elastic.py)",
          lambda: (np.flatnonzero(rows.relax_inequality), np.flatnonzero(rows.relax_equality)))
    clock("solve_constrained (whole)",
          lambda: weighted.solve_constrained(backend, qp.H, qp.g, qp.lb, qp.ub, rows))
    clock("Stack.constraint_rows (whole)", lambda: stack.constraint_rows(conf, ts.DT))
    for c in stack.constraints:
        if c.kind in ("equality", "inequality"):
            clock(f"  {type(c).__name__}({getattr(c, 'name', '')}).rows",
                  lambda c=c: c.rows(conf, ts.DT))
    contact = bench.contacts[0]
    J = np.empty((6, nv))
    clock("    Contact.residual (Jlog6, frame Jacobian, log6)",
          lambda: contact.residual(conf, J))
    clock("finish_step (step-end check)",
          lambda: stack.finish_step(conf, np.zeros(nv), qp.lb, qp.ub))
    _interleaved(cases, out, repeat)
    rows_sum = sum(v for k, v in out.items() if k.startswith("  ") and k.endswith(".rows"))
    out["  ConstraintRows assembly (constraint_rows less the rows)"] = (
        out["Stack.constraint_rows (whole)"] - rows_sum)
    return out


def _interleaved(cases: dict, out: dict, repeat: int) -> None:
    """Median us of each case, calling them in turn (the machine's noise hits all alike)."""
    times = {k: np.empty(repeat) for k in cases}
    clock = time.perf_counter
    for i in range(repeat):
        for label, fn in cases.items():
            start = clock()
            fn()
            times[label][i] = clock() - start
    for label, t in times.items():
        out[label] = 1e6 * float(np.median(t))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ticks", type=int, default=ts.TIMED_TICKS)
    parser.add_argument("--warmup", type=int, default=ts.WARMUP_TICKS)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--cprofile", action="store_true",
                        help="also a cProfile of talos_contacts (top functions, tottime)")
    args = parser.parse_args()
    names = ("talos", "talos_contacts")
    results = {n: [] for n in names}
    for r in range(args.rounds):
        for name in names if r % 2 == 0 else reversed(names):
            results[name].append(run(name, args.ticks, args.warmup))
    keys = [k for k in ORDER if any(k in us for n in names for us, _ in results[n])]
    print(f"us per tick: median over ticks of each part's time in the tick, then median over "
          f"{args.rounds} rounds x {args.ticks} ticks (instrumented)")
    print(f"  {'part':<44} {'talos':>8} {'contacts':>9} {'diff':>8}   calls/tick")
    for k in keys:
        v = [float(np.median([us.get(k, 0.0) for us, _ in results[n]])) for n in names]
        calls = results["talos_contacts"][0][1].get(k)
        c = "" if calls is None else f"{calls:.2f}"
        print(f"  {k:<44} {v[0]:8.1f} {v[1]:9.1f} {v[1] - v[0]:8.1f}   {c}")
    for name in names:
        print(f"\nstandalone on one tick's QP, {name} (median us)")
        for k, v in standalone(name).items():
            print(f"  {k:<58} {v:8.1f}")
    if args.cprofile:
        bench = bt.WbikTick("talos_contacts")
        bench.check = None
        bench.reset()
        for k in range(args.warmup):
            bench.tick(k)
        prof = cProfile.Profile()
        prof.enable()
        for k in range(args.warmup, args.warmup + args.ticks):
            bench.tick(k)
        prof.disable()
        print("\ncProfile, talos_contacts (tottime; cProfile inflates Python calls)")
        pstats.Stats(prof).sort_stats("tottime").print_stats(30)


if __name__ == "__main__":
    main()
