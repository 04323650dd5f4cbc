"""Stack: tasks and constraints laid out as one least-squares problem, built into a QP.

Every tick ``build`` writes each task's residual and Jacobian into preallocated rows, then
forms the QP over the step dq:

    minimise  1/2 dq^T H dq + g^T dq      subject to  lb <= dq <= ub
                                                      l <= C dq <= u,  E dq = f
    H = sum_i J_i^T W_i J_i + lambda I,   g = sum_i J_i^T W_i (gain_i e_i)

that is ``1/2 ||A dq + b||^2 + lambda/2 ||dq||^2`` with A = sqrt(W) J, b = sqrt(W) gain e.
Tasks whose Jacobian is a selection of the identity (posture, damping) skip the rows: they add
their weights to the diagonal of H directly, which on a humanoid removes most of A's rows.

A constraint is rows with a kind: ``rate`` and ``position`` constraints bound the box
(``bound(conf, dt, lb, ub)``); ``inequality`` constraints give rows ``(C, l, u)`` and
``equality`` constraints rows ``(E, f)`` (``rows(conf, dt)``), the same for every solver.
"""

from __future__ import annotations

import numpy as np

from . import kernel
from .configuration import Configuration
from .constraints.collision import CollisionAvoidance
from .constraints.contact import (DRIFT_CAP, JLOG_IDENTITY, PROJECTION_TOLERANCE, Contact,
                                  StepEndCheck)
from .constraints.support import SupportPolygon
from .errors import UnknownNameError, WbikError, number
from .qp import INF, QP, ConstraintRows
from .solvers.nullspace import RANK_TOLERANCE
from .tasks.base import Task, check_unique_names


def _row_keys(keys: np.ndarray, slot: int, constraint) -> None:
    """The keys of one constraint's rows (ConstraintRows.keys): its place in the stack
    (slot) times 2^32 plus each row's id within it, ``constraint.row_ids`` when it names its
    rows (a collision row: its pair), else the row's place."""
    ids = getattr(constraint, "row_ids", None)
    keys[:] = np.arange(len(keys)) if ids is None else ids
    if slot:
        keys += slot << 32


class Stack:
    """Tasks (weighted against each other) and the constraints shared by all of them."""

    def __init__(self, nv: int, tasks: list[Task], constraints: list = (),
                 regularization: float = 1e-9):
        check_unique_names(tasks)
        regularization = number(regularization, "regularization", low=0.0)
        self.nv = nv
        self.tasks = list(tasks)
        self.constraints = list(constraints)
        kinds = {c.kind for c in self.constraints} - {"rate", "position", "inequality",
                                                       "equality"}
        if kinds:
            raise WbikError(f"unknown constraint kind {min(kinds)!r}; valid: rate, "
                            "position, inequality, equality")
        # Rate limits are evaluated first: the position box is clipped into them.
        self._rate = [c for c in constraints if c.kind == "rate"]
        self._position = [c for c in constraints if c.kind == "position"]
        self._inequality = [c for c in constraints if c.kind == "inequality"]
        self._equality = [c for c in constraints if c.kind == "equality"]
        self._rate_dt = self._dt = None
        self._row_buffers = {}  # row counts -> (ConstraintRows, A, lower, upper)
        contacts = [c for c in self._equality if isinstance(c, Contact)]
        self._step_end = StepEndCheck(contacts) if contacts else None
        self._rate_lb, self._rate_ub = np.zeros(nv), np.zeros(nv)
        self.regularization = regularization
        self._robot = None  # the robot whose configurations were checked against the stack

        dense = [t for t in self.tasks if t.selection is None]
        diagonal = [t for t in self.tasks if t.selection is not None]
        for t in diagonal:  # (a task built on a robot with more joints)
            if len(t.selection) and not 0 <= np.min(t.selection) <= np.max(t.selection) < nv:
                raise WbikError(f"task {t.name!r} selects velocity coordinates up to "
                                f"{int(np.max(t.selection))}, the stack has nv = {nv}: build "
                                "the stack and its tasks on one robot")
        rows, start = {}, 0
        for t in dense:
            rows[t.name] = slice(start, start + t.dim)
            start += t.dim
        m = start
        A, b = np.zeros((m, nv)), np.zeros(m)
        self._dense = [(t, A[rows[t.name]], b[rows[t.name]]) for t in dense]
        # A moving target is set for the end of the tick; the feedback (gain) covers that share
        # of its motion over the tick, the feed-forward the rest: (1 - gain) dt v*.
        self._moving = [(t, rows[t.name], np.sqrt(t.weight) * (1.0 - t.gain)) for t in dense]
        sqrt_w = np.concatenate([np.sqrt(t.weight) for t in dense] + [np.zeros(0)])
        self._scale_rows = sqrt_w[:, None].copy()
        self._scale_b = sqrt_w * np.concatenate([np.full(t.dim, t.gain) for t in dense]
                                                + [np.zeros(0)])
        # Diagonal tasks: constant contribution to H's diagonal, residuals scattered into g.
        self._h_diagonal = np.full(nv, float(regularization))
        self._diagonal = []
        for t in diagonal:
            np.add.at(self._h_diagonal, t.selection, t.weight)
            self._diagonal.append((t, np.zeros(t.dim), t.weight * t.gain, t.selection_index))
        # Their rows sqrt(W) I[selection] are constant: kept for least_squares().
        self._diagonal_rows = np.zeros((sum(t.dim for t in diagonal), nv))
        r = 0
        for t in diagonal:
            self._diagonal_rows[r + np.arange(t.dim), t.selection] = np.sqrt(t.weight)
            r += t.dim
        self.qp = QP(H=np.zeros((nv, nv)), g=np.zeros(nv), lb=np.zeros(nv), ub=np.zeros(nv),
                     A=A, b=b, rows=rows, diagonal={t.name: t.selection for t in diagonal})
        self._H_diag_view = self.qp.H.reshape(-1)[:: nv + 1]  # a view on H's diagonal
        # The compiled kernel (wbik.kernel), when active, evaluates the tasks it knows, forms
        # H and g and the box; the rest is evaluated here beside it.
        robot = next((t.robot for t in self.tasks if hasattr(t, "robot")), None)
        self.compiled: set[str] = set()  # names of the tasks the kernel evaluates
        self._kernel = None if robot is None or robot.nv != nv else \
            kernel.stack_kernel(self, robot.model)
        self._python_dense = [d for d in self._dense if d[0].name not in self.compiled]
        self._python_diagonal = [d for d in self._diagonal if d[0].name not in self.compiled]
        self._python_bounds = self._kernel is None or not self._kernel.writes_bounds
        # the kernel writes every task and the box: a weighted solver may build and solve a
        # tick in one kernel call, given the general rows (solve_compiled)
        self.one_call = not (self._python_bounds or self._python_dense
                             or self._python_diagonal)
        # ... and, when every row comes from contacts and support polygons, the kernel writes
        # those too, as long as no contact switches (the key: their versions)
        self._bindable = self.one_call and self.has_rows and all(
            type(c) in (Contact, SupportPolygon) and c._compiled
            for c in self._inequality + self._equality)
        self._versioned = list(dict.fromkeys(
            contacts + [x for c in self._inequality if type(c) is SupportPolygon
                        for x in c.contacts]))
        # ... or, when the rows are one CollisionAvoidance's, the kernel writes those
        self._collisions = self._inequality[0] if (
            self.one_call and len(self._inequality) == 1 and not self._equality
            and type(self._inequality[0]) is CollisionAvoidance
            and self._inequality[0].scene.compiled) else None
        self.step_fraction = 1.0  # of the last step_bound_compiled's step, kept
        self._bound_key = None  # the versions the kernel's rows were bound for
        self._step_end_worst = None  # the kernel's step-end error of this tick, if it has it

    @property
    def priorities(self) -> list[int]:
        return sorted({t.priority for t in self.tasks})

    def least_squares(self) -> tuple[np.ndarray, np.ndarray]:
        """All rows of the last build as one system: cost = 1/2 ||A dq + b||^2 (+ lambda).

        Dense tasks first (``qp.rows``), then the identity-selection tasks. New arrays.
        """
        b_diag = [np.sqrt(t.weight) * (t.gain * e - (0 if t.feedforward is None else
                                                    (1 - t.gain) * self._dt * t.feedforward))
                  for t, e, _, _ in self._diagonal]
        return (np.vstack([self.qp.A, self._diagonal_rows]),
                np.concatenate([self.qp.b, *b_diag]))

    def task(self, name: str) -> Task:
        for t in self.tasks:
            if t.name == name:
                return t
        raise UnknownNameError("task", name, [t.name for t in self.tasks])

    def bounds(self, conf: Configuration, dt: float, lb: np.ndarray, ub: np.ndarray) -> None:
        """lb <= dq <= ub from all constraints: rate boxes (cached per dt), then positions."""
        if dt != self._rate_dt:
            self._rates(conf, dt)
        np.copyto(lb, self._rate_lb)
        np.copyto(ub, self._rate_ub)
        for c in self._position:
            c.bound(conf, dt, lb, ub)

    def _rates(self, conf: Configuration, dt: float) -> None:
        """The rate box for this dt, kept until dt changes."""
        self._rate_lb.fill(-INF)
        self._rate_ub.fill(INF)
        for c in self._rate:
            c.bound(conf, dt, self._rate_lb, self._rate_ub)
        self._rate_dt = dt

    @property
    def has_rows(self) -> bool:
        """Whether any constraint gives general rows (beyond the box)."""
        return bool(self._inequality or self._equality)

    def constraint_rows(self, conf: Configuration, dt: float) -> ConstraintRows | None:
        """The general rows of every constraint at conf, stacked (None if there are none).

        Written into buffers kept per set of row counts (they change only when a collision
        pair comes within range or a contact switches), overwritten at the next call."""
        if not self.has_rows:
            return None
        ineq = [c.rows(conf, dt) for c in self._inequality]
        eq = [c.rows(conf, dt) for c in self._equality]
        key = tuple(len(r[0]) for r in ineq) + tuple(len(r[0]) for r in eq)
        entry = self._row_buffers.get(key)
        if entry is None:
            entry = self._row_buffers[key] = self._allocate_rows(ineq, eq)
        rows, A, lower, upper = entry
        keys = None if self._kernel is None else rows.keys  # (read by the kernel only)
        start = 0
        for slot, (c, (C, low, up)) in enumerate(zip(self._inequality, ineq)):
            end = start + len(C)
            A[start:end] = C
            lower[start:end] = low
            upper[start:end] = up
            if keys is not None:
                _row_keys(keys[start:end], slot, c)
            start = end
        for slot, (c, (E, f)) in enumerate(zip(self._equality, eq), len(self._inequality)):
            end = start + len(E)
            A[start:end] = E
            lower[start:end] = f
            upper[start:end] = f
            if keys is not None:
                _row_keys(keys[start:end], slot, c)
            start = end
        return rows

    def _allocate_rows(self, ineq, eq):
        """Buffers for rows of these counts, and the ConstraintRows of views on them."""
        if len(self._row_buffers) > 64:  # many collision row counts: do not grow forever
            self._row_buffers.clear()
        mi, me = sum(len(r[0]) for r in ineq), sum(len(r[0]) for r in eq)
        A, lower, upper = np.zeros((mi + me, self.nv)), np.zeros(mi + me), np.zeros(mi + me)
        relax = np.concatenate(
            [np.full(len(r[0]), c.relaxable) for c, r in zip(self._inequality, ineq)]
            + [np.full(len(r[0]), c.relaxable) for c, r in zip(self._equality, eq)]
            + [np.zeros(0, dtype=bool)])
        rows = ConstraintRows(A[:mi], lower[:mi], upper[:mi], A[mi:], lower[mi:], relax[:mi],
                              relax[mi:], (*self._inequality, *self._equality),
                              (A, lower, upper), np.zeros(mi + me, dtype=np.int64))
        return rows, A, lower, upper

    def finish_step(self, conf: Configuration, dq: np.ndarray, lb: np.ndarray,
                    ub: np.ndarray) -> tuple[np.ndarray, float]:
        """The step dq (inside the box [lb, ub]) as the constraints allow it once taken, and
        the fraction of it kept: collision avoidance may shorten it (see there), then
        contacts left off their poses by its second-order error are projected back
        (``StepEndCheck``)."""
        fraction = 1.0
        for c in self._inequality:
            if hasattr(c, "limit_step"):
                fraction = min(fraction, c.limit_step(conf, dq))
        if fraction < 1.0:
            dq = dq * fraction
        worst, self._step_end_worst = self._step_end_worst, None  # (this tick's only)
        if self._step_end is not None:
            dq = self._step_end.project(conf, dq, lb, ub, worst)
        return dq, fraction

    def check_robot(self, robot) -> None:
        """A WbikError unless the tasks and constraints were built on ``robot`` (or on one
        loaded alike) and the stack has its nv: a task built on another robot would read
        another frame of this one. ``build`` checks each new robot it sees."""
        if robot.nv != self.nv:
            raise WbikError(f"the stack has nv = {self.nv}, robot {robot.name!r} has nv = "
                            f"{robot.nv}: build the stack on the robot it is solved with")
        robot.check_built_on([*self.tasks, *self.constraints], " (the configuration's robot)")
        self._robot = robot

    def solve_compiled(self, conf: Configuration, dt: float, daqp, dq: np.ndarray) -> int:
        """Build the QP and solve it with ``daqp`` (``kernel.compiled_daqp``) in one kernel
        call, when ``one_call``, under the general rows as DaqpBackend would (the equalities
        eliminated first): daqp's exitflag (> 0: the step, clipped into the box, written into
        dq), or 0 when its solution was not finite. ``qp`` holds the tick's QP after, its
        rows included, for a caller that must solve it otherwise (elastic mode)."""
        self._ready_compiled(conf, dt)
        key = self._row_versions(conf)
        if key is not None and key == self._bound_key:  # the kernel writes the bound rows
            flag = self._kernel.solve_bound_rows(conf, dt, daqp, dq, RANK_TOLERANCE)
            if flag > 0:  # (else the step comes from elastic mode: checked in Python)
                self._step_end_worst = self._kernel.step_end
            return flag
        rows = self.qp.constraints = self.constraint_rows(conf, dt)
        if rows is None:
            return self._kernel.solve(conf, dt, daqp, dq)
        if key is not None:
            self._bind_rows(rows, key)
        return self._kernel.solve_rows(conf, dt, daqp, dq, *rows.stacked, len(rows.C),
                                       RANK_TOLERANCE, rows.keys)

    def _row_versions(self, conf: Configuration) -> tuple | None:
        """For a bindable stack, the versions of its contacts (a contact that just started
        holds its pose first): the layout of the rows the kernel writes. None otherwise."""
        if not self._bindable:
            return None
        for c in self._versioned:
            c.sync(conf)
        return tuple([c.version for c in self._versioned])

    def step_bound_compiled(self, conf: Configuration, dt: float, daqp, dq: np.ndarray):
        """solve_compiled for a tick whose rows the kernel writes itself (bound: contacts and
        support polygons that did not switch; or one CollisionAvoidance's rows), the step
        then taken by conf's integration in the same call when it ends the contacts on their
        poses (no projection), shortened first as collision avoidance's ``limit_step``
        would (``step_fraction``): (the new q, daqp's exitflag). q is None when the caller
        must finish the tick (flag <= 0, ``qp`` then holds the tick's rows; or flag > 0 with
        dq written and a step to project, or q (+) dq not finite: see ``steps_collisions``);
        None (no call) when the rows are not bound this tick (solve_compiled binds them)."""
        self._ready_compiled(conf, dt)
        self.step_fraction = 1.0
        if self._collisions is not None:
            return self._step_collisions(conf, dt, daqp, dq)
        key = self._row_versions(conf)
        if key is None or key != self._bound_key:
            return None
        q = self._kernel.step_bound_rows(conf, dt, daqp, dq, RANK_TOLERANCE,
                                         PROJECTION_TOLERANCE, conf._integrate)
        flag = self._kernel.last_flag
        if flag > 0:
            self._step_end_worst = self._kernel.step_end
        return q, flag

    def _step_collisions(self, conf: Configuration, dt: float, daqp, dq: np.ndarray):
        avoidance = self._collisions
        compiled = avoidance.compiled_rows(conf, dt, 0)
        if compiled is None:  # (not this tick)
            return None
        stamp = conf.stamp
        q = self._kernel.step_collisions(conf, dt, daqp, dq, *compiled, RANK_TOLERANCE,
                                         conf._integrate)
        flag = self._kernel.last_flag
        avoidance.kernel_ticked(stamp)
        if flag < 0:  # (elastic mode: the tick's rows, as the kernel found them)
            self.qp.constraints = self.constraint_rows(conf, dt)
        self.step_fraction = self._kernel.step_fraction
        return q, flag

    @property
    def steps_collisions(self) -> bool:
        """Whether ``step_bound_compiled`` takes this stack's collision ticks in the kernel
        (a q of None with flag > 0 is then a step that q (+) dq cannot take, not one to
        project)."""
        return self._collisions is not None

    def step_compiled(self, conf: Configuration, dt: float, daqp, dq: np.ndarray):
        """solve_compiled for a stack without general rows, the step then taken by conf's
        integration in the same kernel call: (the new q, daqp's exitflag). q is None when there
        is no step (flag <= 0, or 0 for one that is not finite; dq untouched) or when q (+) dq
        is not finite (flag > 0, dq written). conf itself is left to the caller."""
        self._ready_compiled(conf, dt)
        q = self._kernel.step(conf, dt, daqp, dq, conf._integrate)
        return q, 1 if q is not None else self._kernel.last_flag

    def _ready_compiled(self, conf: Configuration, dt: float) -> None:
        """Before a kernel call that builds the tick: conf's robot checked, the rate box for
        this dt, no step-end error of an earlier tick."""
        if conf.robot is not self._robot:
            self.check_robot(conf.robot)
        self._dt = dt
        if dt != self._rate_dt:
            self._rates(conf, dt)
        self._step_end_worst = None

    def _bind_rows(self, rows: ConstraintRows, key: tuple) -> None:
        """Let the kernel write the rows of this layout itself from the next tick on (until
        a contact switches): each contact's and polygon's place in the row buffers. The
        polygons keep their rows in those buffers (``SupportPolygon.active_rows`` reads
        them)."""
        A, lower, upper = rows.stacked
        polygon_rows, start = [], 0
        for c in self._inequality:  # (support polygons only, when bindable)
            end = start + len(c.offsets)
            c.keep_rows_in(A[start:end], lower[start:end], upper[start:end])
            polygon_rows.append(start)
            start = end
        contacts, contact_rows = [], []
        for c in self._equality:
            if c.active:
                contacts.append(c)
                contact_rows.append(start)
                start += c.dim
        step = self._step_end
        self._kernel.bind_rows(A, lower, upper, len(rows.C), contacts, contact_rows,
                               self._inequality, polygon_rows, JLOG_IDENTITY, DRIFT_CAP,
                               None if step is None else step.scratch_data)
        self._bound_key = key

    def build(self, conf: Configuration, dt: float) -> QP:
        """Evaluate all tasks and constraints at conf (already updated) into the QP."""
        if conf.robot is not self._robot:
            self.check_robot(conf.robot)
        qp, self._dt = self.qp, dt
        for task, J, e in self._python_dense:  # raw residuals and Jacobians, in place ...
            task.compute(conf, e, J)
        if self._kernel is not None:  # ... the compiled tasks' too, and all that follows
            if dt != self._rate_dt:
                self._rates(conf, dt)
            self._kernel.build(conf, dt)
        else:
            A, b = qp.A, qp.b  # ... then scaled by sqrt(weight) (and the gain for b)
            np.multiply(A, self._scale_rows, out=A)
            np.multiply(b, self._scale_b, out=b)
            for task, rows, scale in self._moving:
                if task.feedforward is not None:  # a moving target: feed its velocity forward
                    b[rows] -= dt * scale * task.feedforward
            np.dot(A.T, A, out=qp.H)  # np.dot: half the call cost of np.matmul on small arrays
            np.dot(A.T, b, out=qp.g)
            self._H_diag_view += self._h_diagonal
        for task, e, scale, index in self._python_diagonal:
            task.compute(conf, e, None)
            if task.feedforward is not None:
                qp.g[index] += scale * e - task.weight * (1 - task.gain) * dt * task.feedforward
            else:
                qp.g[index] += scale * e
        if self._python_bounds:
            self.bounds(conf, dt, qp.lb, qp.ub)
        qp.constraints = self.constraint_rows(conf, dt)
        return qp
