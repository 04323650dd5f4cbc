"""The seeds' closed forms, with no inequalities: damped pseudo-inverse, weighted
pseudo-inverse, null-space projection and the recursive prioritised solution.

Used to cross-check the QP solvers and as a fast mode (``solver: classical``); with
constraints, the result is clipped into the box afterwards, not optimised under it.
"""

from __future__ import annotations

import time

import numpy as np

from ..configuration import Configuration
from ..errors import LARGEST, WbikError, number, shorten
from ..stack import Stack
from .elastic import finite
from .report import LevelReport, StepReport, active_bounds
from .weighted import check_dt, solve_then_integrate


def damped_pinv(J: np.ndarray, damping: float = 0.0, rcond: float = 1e-12) -> np.ndarray:
    """J^T (J J^T + lambda^2 I)^-1, computed by SVD: V diag(s / (s^2 + lambda^2)) U^T.

    With damping 0 it is the Moore-Penrose pseudo-inverse by SVD (singular values below
    rcond * s_max dropped): exact for any shape and rank. With damping, J J^T + lambda^2 I
    (or J^T J + lambda^2 I for a tall J) is well conditioned and a linear solve is exact and
    several times cheaper than the SVD on small matrices.
    """
    if not 0.0 <= damping <= LARGEST:  # (inf would give NaN, a negative one a pole)
        raise WbikError(f"damping must be in [0, {LARGEST:g}], got {shorten(damping)}")
    m, n = J.shape
    if damping > 0:
        if m <= n:
            return np.linalg.solve(J @ J.T + damping**2 * np.eye(m), J).T
        return np.linalg.solve(J.T @ J + damping**2 * np.eye(n), J.T)
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    inv = np.zeros_like(s)
    keep = s > rcond * (s[0] if len(s) else 0.0)
    inv[keep] = 1.0 / s[keep]
    return (Vt.T * inv) @ U.T


def weighted_pinv(J: np.ndarray, C: np.ndarray, W: np.ndarray) -> np.ndarray:
    """J# = (J^T C J + W)^-1 J^T C: the minimiser of ||J dq - y||_C^2 + ||dq||_W^2 is J# y."""
    return np.linalg.solve(J.T @ C @ J + W, J.T @ C)


def nullspace_projector(J: np.ndarray, rcond: float = 1e-9) -> np.ndarray:
    """N = I - J^+ J: moving along N dq leaves J dq unchanged."""
    return np.eye(J.shape[1]) - damped_pinv(J, 0.0, rcond) @ J


def prioritized(levels: list[tuple[np.ndarray, np.ndarray]], damping: float = 0.0,
                rcond: float = 1e-9) -> np.ndarray:
    """The recursive solution dq = sum_i N_i dq_i, dq_i = (J_i N_i)^# (w_i - J_i sum_k<i N_k dq_k).

    ``levels`` is [(J_i, w_i)], highest priority first; N_1 = I and N_{i+1} projects onto the
    null space of J_1..J_i.
    """
    n = levels[0][0].shape[1]
    dq, N = np.zeros(n), np.eye(n)
    for i, (J, w) in enumerate(levels):
        JN = J @ N
        dq = dq + N @ (damped_pinv(JN, damping, rcond) @ (w - J @ dq))
        if i < len(levels) - 1:  # the last level leaves no null space to anyone
            N = N - damped_pinv(JN, 0.0, rcond) @ JN
    return dq


class ClassicalSolver:
    """Priority levels of the stack solved by ``prioritized`` (desired w_i = -gain e_i)."""

    def __init__(self, stack: Stack, damping: float = 1e-6):
        if not isinstance(stack, Stack):
            raise WbikError(f"a solver needs a wbik.Stack, got {shorten(stack)}")
        if stack.has_rows:
            names = [c.name for c in stack.constraints if c.kind in ("inequality", "equality")]
            raise WbikError(f"the classical solver cannot hold constraint rows "
                            f"({', '.join(names)}): its closed forms know no inequalities; "
                            "use the weighted or the hierarchical solver")
        self.stack = stack
        # (lambda^2 must stay finite: 1e9 squared is 1e18)
        self.damping = number(damping, "the classical solver's damping", low=0.0)
        self.level_stacks = [Stack(stack.nv, [t for t in stack.tasks if t.priority == p])
                       for p in stack.priorities]
        self._lb, self._ub = np.zeros(stack.nv), np.zeros(stack.nv)
        self.report = StepReport()
        self.failures = 0

    def solve(self, conf: Configuration, dt: float) -> np.ndarray:
        check_dt(dt)
        t0 = time.perf_counter()
        systems = []
        for level in self.level_stacks:
            level.build(conf, dt)
            A, b = level.least_squares()
            systems.append((A, -b))
        self.stack.bounds(conf, dt, self._lb, self._ub)
        try:
            dq = prioritized(systems, self.damping)
        except (ValueError, ArithmeticError) as exc:  # numpy's LinAlgError is a ValueError
            dq, status = None, f"failed: {exc}"
        else:
            status = "solved" if finite(dq) else "failed: non-finite"
        ok = status == "solved"
        if ok:
            dq = np.minimum(np.maximum(dq, self._lb), self._ub)
        else:  # a zero step, as the QP solvers give: never NaN
            self.failures += 1
            dq = np.zeros(self.stack.nv)
        self._systems, self._dq = systems, dq
        self.report = StepReport(ok, status, time.perf_counter() - t0)
        return dq.copy()

    step = solve_then_integrate

    def levels(self) -> list[LevelReport]:
        active = active_bounds(self._dq, self._lb, self._ub)
        return [LevelReport(p, float(np.linalg.norm(A @ self._dq - w)), active)
                for p, (A, w) in zip(self.stack.priorities, self._systems)]
