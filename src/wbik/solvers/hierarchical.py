"""The hierarchical solver: one QP per priority level, each keeping what the levels above
achieved, the joint and velocity limits holding at every level.

Level k minimises its own cost 1/2 ||A_k dq + b_k||^2 (+ lambda/2 ||dq||^2) under the box
lb <= dq <= ub and the equalities A_j dq = A_j dq_{k-1} for every level j < k. All
minimisers of a least-squares cost share A dq, so these equalities are exactly "keep what
level j achieved" (its optimal set), and dq_{k-1} satisfies them: no level can make the
tick infeasible. A level whose QP still fails is dropped (reported), the levels above kept.
Single level: the weighted solver's QP, so the same step.

The general constraint rows (collisions, contacts) hold at every level. When they cannot
all hold, the first level to meet them relaxes them in elastic mode (``solvers.elastic``);
the levels below keep the rows widened to that step, so they stay feasible and keep to the
least violation the level found.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg

from .. import kernel
from ..configuration import Configuration
from ..stack import Stack
from .backends import make_backend
from .elastic import finite, relax_to, solve_constrained, solved, stacked_rows
from .nullspace import RANK_TOLERANCE
from .report import LevelReport, StepReport, active_bounds
from .weighted import DEFAULT_BACKEND, check_dt, solve_then_integrate

# Below the top level the level's own Hessian is nearly singular on the directions that the
# levels above fix (only lambda acts there), which makes the QP slow and fragile. Adding
# rho ||E (dq - dq_above)||^2 changes nothing on the feasible set E dq = E dq_above, so the
# solution is the same, and the Hessian H + rho E^T E is well conditioned. A back end that
# eliminates the equalities (daqp) solves on that set itself, where the term vanishes: it is
# tried first on the level's own H, and the conditioned QP only where it does not apply.
EQUALITY_CONDITIONING = 1.0
# A level above the last rarely fixes every direction (feet and CoM leave the arms free):
# its lambda only picks one step of its optimal set, and the levels below re-optimise over
# that whole set through the equalities. 1e-6 there (1e-9 would leave the Hessian numerically
# singular and daqp 3x slower) moves the level's own residual by ~lambda / sigma^2 at most.
UPPER_LEVEL_REGULARIZATION = 1e-6


def independent_rows(E: np.ndarray, tolerance: float) -> np.ndarray:
    """A maximal set of linearly independent rows of E (rank-revealing pivoted QR)."""
    if not len(E):
        return E
    _, R, order = scipy.linalg.qr(E.T, mode="economic", pivoting=True, check_finite=False)
    diag = np.abs(np.diag(R))
    rank = int(np.sum(diag > tolerance * diag[0])) if diag[0] > 0 else 0
    return E[np.sort(order[:rank])]


class HierarchicalSolver:
    """Strict priorities between the stack's levels (task.priority, 0 = highest)."""

    def __init__(self, stack: Stack, backend: str = DEFAULT_BACKEND,
                 rank_tolerance: float = 1e-9, **backend_options):
        self.stack = stack
        self.priorities = stack.priorities
        last = len(self.priorities) - 1
        self.level_stacks = [Stack(stack.nv, [t for t in stack.tasks if t.priority == p],
                              regularization=stack.regularization if k == last else
                              max(stack.regularization, UPPER_LEVEL_REGULARIZATION))
                        for k, p in enumerate(self.priorities)]
        self.backend = make_backend(backend, **backend_options)
        self.rank_tolerance = rank_tolerance
        self.report = StepReport()
        self.failures = 0
        self._lb, self._ub = np.zeros(stack.nv), np.zeros(stack.nv)
        self._dq = np.zeros(stack.nv)
        self._trace = []  # per level: (status, step after the level); None: see _steps
        self._dt = None  # the last dt checked
        # The compiled kernel solves the levels in one call when it builds every level's
        # tasks and daqp is its back end (and writes the box, when it can: into the stack's
        # buffers); the levels in Python when that call fails.
        self._daqp = getattr(self.backend, "compiled", None)
        self._compiled = self._box = None
        if self._daqp is not None and all(
                s._kernel is not None and not (s._python_dense or s._python_diagonal)
                for s in self.level_stacks):
            if not stack._python_bounds:
                self._box = stack._kernel
                self._lb, self._ub = stack.qp.lb, stack.qp.ub
            self._steps = np.zeros((len(self.level_stacks), stack.nv))
            self._compiled = kernel.compiled.Hierarchy(
                [s._kernel for s in self.level_stacks],
                [s._diagonal_rows for s in self.level_stacks], self._lb, self._ub,
                self._steps, EQUALITY_CONDITIONING, self._box)
        # ... and takes the step in that call too (step), when the stack has no general rows
        self._one_step = self._compiled is not None and not stack.has_rows

    def _solve_level(self, qp, rows, E, dq):
        """(step, relaxed rows) of the level QP under the box, the constraint rows and
        E dq' = E dq; (None, {}) if it fails.

        Below the top, the rows are widened to hold the level above's step dq: daqp's
        tolerance leaves it slightly outside a row it holds (~1e-13 seen), and a level left
        no freedom along those rows (E fixing the rest) would find no step at all (seen on
        TALOS's hierarchical self-collision run: elastic mode, up to 0.6 s a tick)."""
        lb, ub, backend = self._lb, self._ub, self.backend
        if E is None:
            return solve_constrained(backend, qp.H, qp.g, lb, ub, rows)
        if rows is not None:
            rows = relax_to(rows, dq)
        f = E @ dq
        eliminated = getattr(backend, "eliminated", None)
        if eliminated is not None:
            C, l, u, E_all, f_all = (None, None, None, E, f) if rows is None else \
                stacked_rows(rows, E, f)
            x = solved(eliminated, qp.H, qp.g, lb, ub, C, l, u, E_all, f_all)
            if x is not None:
                return x, {}
        H = qp.H + EQUALITY_CONDITIONING * (E.T @ E)
        g = qp.g - EQUALITY_CONDITIONING * (E.T @ f)
        sol, relaxed = solve_constrained(backend, H, g, lb, ub, rows, E, f)
        if finite(sol):
            return sol, relaxed
        # Dependent rows (say, more constraints above than joints) can stall the solver:
        # keep an independent subset, which constrains the same steps.
        E = independent_rows(E, self.rank_tolerance)
        if len(E):
            return solve_constrained(backend, H, g, lb, ub, rows, E, E @ dq)
        return solve_constrained(backend, H, g, lb, ub, rows)

    def _solve_levels(self, conf, dt, rows):
        """(step, relaxed rows) of the level QPs in turn; the step None if the highest
        level failed. Records each level's outcome in ``_trace``."""
        dq, kept, relaxed = None, [], {}  # kept: rows of the levels solved so far
        trace = self._trace = []
        for k, level in enumerate(self.level_stacks):
            qp = level.build(conf, dt)
            try:
                sol, level_relaxed = self._solve_level(qp, rows, np.vstack(kept) if kept else
                                                       None, dq)
            except (ValueError, RuntimeError, ArithmeticError):
                sol, level_relaxed = None, {}
            if not finite(sol):
                trace.append(("failed: level dropped", dq, {}))
                if dq is None:
                    break  # the highest level failed: zero step
                continue
            dq = sol
            if level_relaxed:  # the levels below keep to this relaxation, no further
                rows = relax_to(rows, np.minimum(np.maximum(dq, self._lb), self._ub))
                relaxed.update(level_relaxed)
            trace.append(("relaxed" if level_relaxed else "solved", dq, level_relaxed))
            if k < len(self.level_stacks) - 1:
                A = level.least_squares()[0]
                kept.append(A[np.any(A != 0, axis=1)])  # zero rows (weight 0) constrain nothing
        return dq, relaxed

    def _ready_compiled(self, conf, dt) -> None:
        """Before a kernel call that solves the levels: conf's robot checked, the box
        written (or the rate box the kernel writes it from, for this dt)."""
        for level in self.level_stacks:
            if conf.robot is not level._robot:
                level.check_robot(conf.robot)
            level._dt = dt  # (least_squares reads it)
        stack = self.stack
        if self._box is None:
            stack.bounds(conf, dt, self._lb, self._ub)
        elif dt != stack._rate_dt:  # (the kernel writes the box from the rate box)
            stack._rates(conf, dt)

    def _solve_compiled(self, conf, dt, rows) -> bool:
        """Every level solved in one kernel call (``_steps``, ``_trace``); False if one
        failed, for the Python levels to solve it again (dropping a level, elastic mode)."""
        self._ready_compiled(conf, dt)
        stacked = (None, None, None) if rows is None else rows.stacked
        flag = self._compiled.solve(conf, dt, self._daqp, *stacked,
                                    0 if rows is None else len(rows.C), RANK_TOLERANCE,
                                    None if rows is None else rows.keys)
        if flag <= 0:
            return False
        self._trace = None  # (levels() reads the steps)
        return True

    def _checked(self, dt: float) -> None:
        if dt is not self._dt:  # (the same float object every tick: checked once)
            check_dt(dt)
            self._dt = dt

    def solve(self, conf: Configuration, dt: float) -> np.ndarray:
        self._checked(dt)
        t0 = time.perf_counter()
        rows = self.stack.constraint_rows(conf, dt)
        solved = self._compiled is not None and self._solve_compiled(conf, dt, rows)
        return self._finish(conf, dt, rows, solved, t0)

    def _finish(self, conf, dt, rows, solved: bool, t0: float) -> np.ndarray:
        """The tick from the kernel's outcome on (solved: every level's step in
        ``_steps``; else the levels are solved here): the clip, the report, the step
        check; the step returned (a copy)."""
        report = self.report
        if solved:
            dq, relaxed = self._steps[-1], {}
        else:
            if self._compiled is None:  # (else the box is written already)
                self.stack.bounds(conf, dt, self._lb, self._ub)
            dq, relaxed = self._solve_levels(conf, dt, rows)
        report.relaxed = relaxed
        if dq is not None:
            self._dq = np.minimum(np.maximum(dq, self._lb), self._ub)
            report.ok, report.status = True, "relaxed" if relaxed else "solved"
            if rows is not None:
                self._dq, report.step_fraction = self.stack.finish_step(conf, self._dq,
                                                                        self._lb, self._ub)
        else:
            self.failures += 1
            self._dq = np.zeros(self.stack.nv)
            report.ok, report.status = False, "failed at the highest level"
        report.solve_time = time.perf_counter() - t0
        return self._dq.copy()

    def step(self, conf: Configuration, dt: float) -> np.ndarray:
        """Solve one tick and take its step: ``conf.integrate(self.solve(conf, dt))``, the
        step dq returned. On the kernel path, a stack without general rows solves every
        level and integrates in one kernel call (``report.solve_time`` then includes the
        integration)."""
        if not self._one_step or conf._integrate is None:
            return solve_then_integrate(self, conf, dt)
        self._checked(dt)
        t0 = time.perf_counter()
        self._ready_compiled(conf, dt)
        dq = np.empty(self.stack.nv)
        q = self._compiled.step(conf, dt, self._daqp, RANK_TOLERANCE, dq, conf._integrate)
        if q is None:  # a level failed (solved here, as solve does), or q (+) dq is not finite
            solved = self._compiled.last_flag > 0
            if solved:
                self._trace = None
            dq = self._finish(conf, dt, None, solved, t0)
            conf.integrate(dq)  # (a step that is not finite: WbikError, as solve's would)
            return dq
        self._trace = None  # (levels() reads the steps)
        report = self.report
        report.relaxed, report.ok, report.status = {}, True, "solved"
        self._dq = dq
        report.solve_time = time.perf_counter() - t0
        conf.integrated_to(q)
        return dq.copy()

    def levels(self) -> list[LevelReport]:
        """Per level of the last solve: residual at the returned step, bounds active at the
        level's own solution, slack (how much it moved the rows of the levels above: zero up
        to solver tolerance when the hierarchy holds), freedom left to it, status."""
        if self._trace is None:  # the last solve was the kernel's: every level solved
            self._trace = [("solved", x, {}) for x in self._steps.copy()]
        systems = [lvl.least_squares() for lvl in self.level_stacks]
        out, rank = [], 0
        for k, (p, (A, b)) in enumerate(zip(self.priorities, systems)):
            status, x_k, relaxed = (self._trace[k] if k < len(self._trace) else
                                    ("skipped", None, {}))
            slack, active = 0.0, []
            if x_k is not None:
                active = active_bounds(x_k, self._lb, self._ub)
                for j in range(k):
                    x_j = self._trace[j][1]
                    if x_j is not None:
                        slack = max(slack, float(np.max(np.abs(systems[j][0] @ (x_k - x_j)),
                                                        initial=0.0)))
            out.append(LevelReport(p, float(np.linalg.norm(A @ self._dq + b)), active, slack,
                                   self.stack.nv - rank, status, dict(relaxed)))
            rank = min(self.stack.nv, rank + int(np.linalg.matrix_rank(A)) if len(A) else rank)
        return out
