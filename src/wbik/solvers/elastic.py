"""Solving under the general constraint rows without ever failing for want of feasibility.

First the QP as stated; when it fails, the QP under the rows' firm bounds, if a source has
any (``firm_lower``: collision rows without their push of a pair back out to the aim, which
a row that barely moves with dq may not manage within the velocity limits). Only when that
fails too (the rows cannot all hold: a start inside a collision's safety distance, a row
fighting a velocity limit) is it solved in elastic mode, on the firm rows,
lexicographically, in two QPs. The first finds the least violation: every relaxable row gets
a slack, ``l <= C dq + |C_i| s <= u``, and ``||s||^2`` is minimised under the box (with a
tiny ``||dq||^2`` that keeps the QP strictly convex), each row's slack measured along its own
gradient, so that a row that barely moves with dq is as well conditioned as any other. The
second solves the tasks under the rows widened by exactly that violation. So the step
violates the rows as little as the box allows, and the tasks share only what is left. The
box itself is never relaxed, nor are rows marked hard (nor the equalities a hierarchy adds).
A feasible tick therefore costs no more than before and gets the exact constrained step.
(One weighted QP, slack penalised far above the tasks, would do the same in exact
arithmetic; but on a humanoid whose feet weigh 1e5 that weight is ~1e11 times H's smallest
diagonal, and daqp then failed on it.)
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..qp import INF, ConstraintRows

LEAST_VIOLATION_DAMPING = 1e-6  # the first QP's weight on ||dq||^2 against ||s||^2
RELAXED_TOLERANCE = 1e-9  # a row violated by more than this (its units per tick) is reported


def finite(x) -> bool:
    """A solution that is there and holds no NaN or infinity."""
    return x is not None and math.isfinite(x.sum())


def solved(solve, *args):
    """solve(*args), or None when it fails or gives a solution that is not finite."""
    try:
        x = solve(*args)
    except (ValueError, RuntimeError, ArithmeticError):
        return None
    return x if finite(x) else None


def solve_constrained(backend, H, g, lb, ub, rows: ConstraintRows | None = None,
                      E: np.ndarray | None = None, f: np.ndarray | None = None,
                      stated: bool = True):
    """(x, relaxed): x minimises the QP under the box, the rows and the hard equalities
    ``E x = f``, or, when that fails, the elastic problem; None if even that fails.
    ``relaxed`` maps the label of every row that x violates to the violation.
    stated=False: the QP as stated failed already (the compiled kernel tried it): the
    elastic problem straight away."""
    if rows is None:
        return solved(backend.solve, H, g, lb, ub, None, None, None, E, f), {}
    if not stated:
        x = None
    elif E is None and rows.stacked is not None and hasattr(backend, "solve_stacked"):
        x = solved(backend.solve_stacked, H, g, lb, ub, len(rows.C), *rows.stacked)
    else:
        C, l, u, E_all, f_all = stacked_rows(rows, E, f)
        x = solved(backend.solve, H, g, lb, ub, C, l, u, E_all, f_all)
    if x is not None:
        return x, {}
    firm = firm_rows(rows)
    if firm is not None:  # (their push back out to the aim dropped: a no-closing row)
        x = solved(backend.solve, H, g, lb, ub, *stacked_rows(firm, E, f))
        if x is not None:
            return x, {}
        rows = firm
    soft_i, soft_e = np.flatnonzero(rows.relax_inequality), np.flatnonzero(rows.relax_equality)
    if not (len(soft_i) or len(soft_e)):
        return None, {}
    return _elastic(backend, H, g, lb, ub, rows, E, f, soft_i, soft_e)


def firm_rows(rows: ConstraintRows) -> ConstraintRows | None:
    """The rows with their sources' firm lower bounds where those are lower (``firm_lower``:
    collision rows without the push of a pair back out to the aim; never tighter than the
    rows, which a hierarchy's lower level has widened), or None when none is lower."""
    firm, start = [], 0
    for c in rows.sources:
        if c.kind == "inequality":
            n = len(c.labels)
            if hasattr(c, "firm_lower"):
                firm.append((slice(start, start + n), c))
            start += n
    if not firm or start != len(rows.l):
        return None
    lower = rows.l.copy()
    for at, c in firm:
        np.minimum(lower[at], c.firm_lower(), out=lower[at])
    if np.array_equal(lower, rows.l):
        return None
    return replace(rows, l=lower, stacked=None, keys=None)


def stacked_rows(rows: ConstraintRows, E, f):
    """(C, l, u, E, f): the rows' inequalities (None if none) and their equalities with
    E x = f after them (None if none at all)."""
    C = rows.C if len(rows.C) else None
    l, u = (rows.l, rows.u) if C is not None else (None, None)
    blocks = [(M, v) for M, v in ((rows.E, rows.f), (E, f)) if M is not None and len(M)]
    if not blocks:
        return C, l, u, None, None
    if len(blocks) == 1:
        return C, l, u, *blocks[0]
    return C, l, u, np.vstack([b[0] for b in blocks]), np.concatenate([b[1] for b in blocks])


def _elastic(backend, H, g, lb, ub, rows, E, f, soft_i, soft_e):
    least = _least_violation(backend, lb, ub, rows, E, f, soft_i, soft_e)
    if least is None:
        return None, {}
    # the tasks under the rows widened to what the least violation's step reaches
    x = solved(backend.solve, H, g, lb, ub, *stacked_rows(relax_to(rows, least), E, f))
    if x is None:  # (numerically at the edge of the widened rows)
        x = least
    dq = np.minimum(np.maximum(x, lb), ub)
    return dq, violations(rows, dq)


def _least_violation(backend, lb, ub, rows, E, f, soft_i, soft_e):
    """The first QP of elastic mode: its step dq (clipped into the box), or None when even
    it fails (the box and the hard rows conflict)."""
    n, ki, ke = len(lb), len(soft_i), len(soft_e)
    k = ki + ke
    norms = np.concatenate([np.linalg.norm(rows.C[soft_i], axis=1),
                            np.linalg.norm(rows.E[soft_e], axis=1)])
    # (a row that dq cannot move at all keeps its own units)
    scale = np.where(norms > 0.0, norms, 1.0)
    Hx = np.diag(np.concatenate([np.full(n, LEAST_VIOLATION_DAMPING), np.ones(k)]))
    lbx = np.concatenate([lb, np.full(k, -INF)])
    ubx = np.concatenate([ub, np.full(k, INF)])
    Ci = np.hstack([rows.C, np.zeros((len(rows.C), k))])
    Ci[soft_i, n + np.arange(ki)] = scale[:ki]
    Ee = np.hstack([rows.E, np.zeros((len(rows.E), k))])
    Ee[soft_e, n + ki + np.arange(ke)] = scale[ki:]
    fe = rows.f
    if E is not None and len(E):
        Ee = np.vstack([Ee, np.hstack([E, np.zeros((len(E), k))])])
        fe = np.concatenate([rows.f, f])
    x = solved(backend.solve, Hx, np.zeros(n + k), lbx, ubx, Ci if len(Ci) else None,
               rows.l if len(Ci) else None, rows.u if len(Ci) else None,
               Ee if len(Ee) else None, fe if len(Ee) else None)
    return None if x is None else np.minimum(np.maximum(x[:n], lb), ub)


def violations(rows: ConstraintRows, dq: np.ndarray) -> dict[str, float]:
    """Label -> how far dq is outside each violated row (its units per tick)."""
    out = {}
    if len(rows.C):
        Cdq = rows.C @ dq
        gap = np.maximum(rows.l - Cdq, Cdq - rows.u)
        for i in np.flatnonzero(gap > RELAXED_TOLERANCE):
            out[rows.labels_inequality[i]] = float(gap[i])
    if len(rows.E):
        gap = np.abs(rows.E @ dq - rows.f)
        for i in np.flatnonzero(gap > RELAXED_TOLERANCE):
            out[rows.labels_equality[i]] = float(gap[i])
    return out


def relax_to(rows: ConstraintRows, dq: np.ndarray) -> ConstraintRows:
    """The rows widened just enough for dq to satisfy them (a hierarchy's lower levels keep
    the step of the level above feasible, relaxed or not): the same rows, the bounds moved
    to C dq (the equalities' to E dq)."""
    Cdq = rows.C @ dq
    return ConstraintRows(rows.C, np.minimum(rows.l, Cdq), np.maximum(rows.u, Cdq), rows.E,
                          rows.E @ dq, rows.relax_inequality, rows.relax_equality,
                          rows.sources)
