"""Solving under the general constraint rows without ever failing for want of feasibility.

First the QP as stated. Only when it fails (the rows cannot all hold: a start inside a
collision's safety distance, a row fighting a velocity limit) is it solved in elastic mode:
every relaxable row gets a slack s, ``l <= C dq + s <= u``, penalised by
``RELAXATION_WEIGHT * (1 + max diag H) * ||s||^2``, far above every task, so the step violates
the rows as little as the box allows and the tasks share only what is left. The box itself is
never relaxed, nor are rows marked hard (nor the equalities a hierarchy adds).
A feasible tick therefore costs no more than before and gets the exact constrained step.
"""

from __future__ import annotations

import math

import numpy as np

from ..qp import INF, ConstraintRows

RELAXATION_WEIGHT = 1e6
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
    soft_i, soft_e = np.flatnonzero(rows.relax_inequality), np.flatnonzero(rows.relax_equality)
    if not (len(soft_i) or len(soft_e)):
        return None, {}
    return _elastic(backend, H, g, lb, ub, rows, E, f, soft_i, soft_e)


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
    n, k = len(g), len(soft_i) + len(soft_e)
    Hx = np.zeros((n + k, n + k))
    Hx[:n, :n] = H
    Hx[range(n, n + k), range(n, n + k)] = RELAXATION_WEIGHT * (1.0 + np.max(np.diag(H)))
    gx = np.concatenate([g, np.zeros(k)])
    lbx = np.concatenate([lb, np.full(k, -INF)])
    ubx = np.concatenate([ub, np.full(k, INF)])
    Ci = np.hstack([rows.C, np.zeros((len(rows.C), k))])
    Ci[soft_i, n + np.arange(len(soft_i))] = 1.0
    Ee = np.hstack([rows.E, np.zeros((len(rows.E), k))])
    Ee[soft_e, n + len(soft_i) + np.arange(len(soft_e))] = 1.0
    if E is not None and len(E):
        Ee = np.vstack([Ee, np.hstack([E, np.zeros((len(E), k))])])
        fe = np.concatenate([rows.f, f])
    else:
        fe = rows.f
    x = solved(backend.solve, Hx, gx, lbx, ubx, Ci if len(Ci) else None,
              rows.l if len(Ci) else None, rows.u if len(Ci) else None,
              Ee if len(Ee) else None, fe if len(Ee) else None)
    if x is None:
        return None, {}
    dq = x[:n].copy()
    return dq, violations(rows, np.minimum(np.maximum(dq, lb), ub))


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
