"""The weighted solver: all tasks in one QP per tick."""

from __future__ import annotations

import time

import numpy as np

from .. import kernel
from ..configuration import Configuration
from ..errors import number
from ..stack import Stack
from .backends import make_backend
from .elastic import finite, solve_constrained
from .report import LevelReport, StepReport, active_bounds

DEFAULT_BACKEND = "daqp"


def check_dt(dt: float) -> None:
    """A tick length must be a finite number > 0 s (not a boolean)."""
    number(dt, "dt", low=0.0, low_open=True)


def solve_then_integrate(solver, conf: Configuration, dt: float) -> np.ndarray:
    """Solve one tick and take its step: ``conf.integrate(solver.solve(conf, dt))``; dq."""
    dq = solver.solve(conf, dt)
    conf.integrate(dq)
    return dq


def _clip(x, lb, ub, out) -> bool:
    if not finite(x):
        return False
    np.minimum(np.maximum(x, lb, out=out), ub, out=out)
    return True


class WeightedSolver:
    """One QP per tick over the step dq (see ``Stack``); bounds always hold on the result.

    Priorities are ignored: every task is weighted against every other. General constraint
    rows (collisions, contacts) hold too; relaxable rows that cannot all hold are relaxed in
    elastic mode and reported in ``report.relaxed``. A failed solve is reported in ``report``
    and counted in ``failures`` and yields a zero step, so the caller never receives NaN.
    """

    def __init__(self, stack: Stack, backend: str = DEFAULT_BACKEND, **backend_options):
        self.stack = stack
        self.backend = make_backend(backend, **backend_options)
        self.report = StepReport()
        self.failures = 0
        self._dq = np.zeros(stack.nv)
        # x clipped into the box, False when x is not finite: the kernel's when active
        self._clip = kernel.compiled.clip if kernel.active() else _clip
        self._dt = None  # the last dt checked
        # the kernel's daqp when the stack lets the kernel build and solve a tick in one call
        self._one_call = getattr(self.backend, "compiled", None) if stack.one_call else None
        # ... and take the step in that call too (step), when the stack has no general rows
        self._one_step = None if stack.has_rows else self._one_call

    def _checked(self, dt: float) -> None:
        if dt is not self._dt:  # (the same float object every tick: checked once)
            check_dt(dt)
            self._dt = dt

    def solve(self, conf: Configuration, dt: float) -> np.ndarray:
        """The step dq (tangent space, length nv) for one tick of length dt."""
        self._checked(dt)
        t0 = time.perf_counter()
        dq = np.empty(self.stack.nv)
        flag = None
        if self._one_call is not None:  # build, solve and clip in one kernel call
            flag = self.stack.solve_compiled(conf, dt, self._one_call, dq)
        return self._finish(conf, dt, flag, dq, t0)

    def _finish(self, conf: Configuration, dt: float, flag: int | None, dq: np.ndarray,
                t0: float) -> np.ndarray:
        """The tick from the kernel's exitflag on (its step in dq when flag > 0; None: the
        tick is built and solved here): elastic mode when its rows could not all hold, the
        clip, the report, the step check; the step returned (a copy)."""
        report = self.report
        relaxed, solved = {}, False
        if flag is not None:
            qp = self.stack.qp
            ok, status = flag > 0, "failed" if flag < 0 else "failed: non-finite"
            # rows that could not all hold (flag < 0): solved again below, relaxed
            solved = ok or flag == 0 or qp.constraints is None
        else:
            qp = self.stack.build(conf, dt)
        rows = qp.constraints
        if not solved:
            if rows is None:  # the box only: the hot path of most stacks
                try:
                    x = self.backend.solve(qp.H, qp.g, qp.lb, qp.ub)
                except (ValueError, RuntimeError, ArithmeticError) as exc:  # solver breakdown
                    x, status = None, f"failed: {exc}"
                else:
                    status = "failed"
            else:  # (the QP as stated was tried already if the kernel solved it)
                x, relaxed = solve_constrained(self.backend, qp.H, qp.g, qp.lb, qp.ub, rows,
                                               stated=self._one_call is None)
                status = "failed: infeasible hard constraints"
            # Solver tolerances let x creep ~1e-6 past a bound: project onto the box.
            ok = x is not None and self._clip(x, qp.lb, qp.ub, dq)
            if x is not None:  # (read when not ok: the clip found NaN or infinity)
                status = "failed: non-finite"
        self._record(ok, dq, status, relaxed)
        if ok and rows is not None:
            self._dq, report.step_fraction = self.stack.finish_step(conf, self._dq, qp.lb, qp.ub)
        report.solve_time = time.perf_counter() - t0
        return self._dq.copy()

    def step(self, conf: Configuration, dt: float) -> np.ndarray:
        """Solve one tick and take its step: ``conf.integrate(self.solve(conf, dt))``, the
        step dq returned. On the kernel path, a stack without general rows, or one whose
        rows the kernel writes itself (contacts and support polygons, or one collision
        avoidance), does both in one kernel call (``report.solve_time`` then includes the
        integration)."""
        stack = self.stack
        if self._one_call is None or conf._integrate is None:
            return solve_then_integrate(self, conf, dt)
        self._checked(dt)
        t0 = time.perf_counter()
        dq = np.empty(stack.nv)
        if self._one_step is not None:
            q, flag = stack.step_compiled(conf, dt, self._one_step, dq)
            self._record(flag > 0, dq, "failed" if flag < 0 else "failed: non-finite", {})
        else:
            taken = stack.step_bound_compiled(conf, dt, self._one_call, dq)
            if taken is None:  # (rows not bound this tick)
                return solve_then_integrate(self, conf, dt)
            q, flag = taken
            if q is None and (flag <= 0 or not stack.steps_collisions):
                # the tick finished here, as solve would (the step not taken)
                dq = self._finish(conf, dt, flag, dq, t0)
                conf.integrate(dq)
                return dq
            self._record(True, dq, "", {})
            self.report.step_fraction = stack.step_fraction
        self.report.solve_time = time.perf_counter() - t0
        if q is not None:
            conf.integrated_to(q)
        else:  # a failed tick's zero step (or the reason why q (+) dq is not finite)
            conf.integrate(self._dq)
        return self._dq.copy()

    def _record(self, ok: bool, dq: np.ndarray, status: str, relaxed: dict) -> None:
        """The tick's outcome: the step dq (ok), or a failure (status; a zero step)."""
        report = self.report
        report.relaxed = relaxed
        if ok:
            self._dq = dq
            report.ok, report.status = True, "relaxed" if relaxed else "solved"
        else:
            self.failures += 1
            self._dq = np.zeros(self.stack.nv)
            report.ok, report.status = False, status

    def levels(self) -> list[LevelReport]:
        """The last solve, as one level: residual, active bounds (computed on demand)."""
        qp, dq = self.stack.qp, self._dq
        A, b = self.stack.least_squares()
        return [LevelReport(min(self.stack.priorities, default=0),
                            float(np.linalg.norm(A @ dq + b)),
                            active_bounds(dq, qp.lb, qp.ub), 0.0, self.stack.nv,
                            self.report.status, dict(self.report.relaxed))]
