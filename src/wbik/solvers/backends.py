"""QP back ends: daqp, proxsuite (kept and warm-started), and any solver of qpsolvers.

Each back end solves

    minimise 1/2 x^T H x + g^T x   subject to   lb <= x <= ub   (optional box)
                                                l <= C x <= u   (optional general rows)
                                                E x = f         (optional equalities)

and returns x, or None when the solve failed (never NaN). Bounds at +-INF mean "none".
"""

from __future__ import annotations

import numpy as np

from .. import kernel
from ..errors import UnknownNameError, WbikError, clip, shorten
from ..qp import INF
from .nullspace import RANK_TOLERANCE, reduced_solve


class QPFailure(RuntimeError):
    """A back end that raised instead of returning (qpsolvers' ProblemError: quadprog on a
    Hessian that is not positive definite, say): the solvers catch it as a failed solve (a
    zero step, reported), it never escapes to the user as a traceback."""


class DaqpBackend:
    """daqp's dual active-set method; the box is passed as simple bounds. Equality rows are
    eliminated first (``solvers.nullspace``: as many coordinates as rows written in terms of
    the others; the same minimiser, a cheaper solve); where that does not apply (dependent
    rows), they are passed as rows of sense 5.

    eps_prox < 0 lets daqp regularise a Hessian only if it must; eps_prox > 0 forces its
    proximal-point iterations, which converge to the exact solution of an ill-conditioned
    Hessian (a lower priority level, nearly singular on the directions the levels above
    fix) at the cost of a well-conditioned one.
    """

    name = "daqp"

    def __init__(self, eps: float = 1e-10, eps_prox: float = -1.0):
        # daqp's C solver called by the compiled kernel (None on the Python path), which a
        # WeightedSolver hands to the kernel for a whole tick; else daqp's Python solve
        self._solve = kernel.daqp_solver(eps, eps_prox)
        self.compiled = self._solve if kernel.calls_daqp() else None
        self._cache = {}  # shapes -> (empty A, sense): allocated once per shape

    def eliminated(self, H, g, lb, ub, C, l, u, E, f):
        """x with the equality rows E x = f eliminated (C, l, u: inequality rows, or None),
        or None where the elimination does not apply (dependent rows) or its QP fails."""
        if C is None:
            key = ("no rows", len(g))
            if key not in self._cache:
                self._cache[key] = (np.zeros((0, len(g))), np.zeros(0))
            C, l = self._cache[key]
            u = l
        if self.compiled is not None:
            return self.compiled.reduced(H, g, lb, ub, C, l, u, E, f, RANK_TOLERANCE)
        return reduced_solve(self._solve, H, g, lb, ub, C, l, u, E, f)

    def solve(self, H, g, lb=None, ub=None, C=None, l=None, u=None, E=None, f=None):
        if C is None and E is None and lb is not None:  # the per-tick case: a box only
            key = len(g)
            if key not in self._cache:
                self._cache[key] = (np.zeros((0, key)), np.zeros(key, dtype=np.intc))
            A, sense = self._cache[key]
            return self._solve(H, g, A, ub, lb, sense)
        if E is not None and len(E) and lb is not None:
            x = self.eliminated(H, g, lb, ub, C, l, u, E, f)
            if x is not None:
                return x
        n = len(g)
        nb = 0 if lb is None else n
        mi = 0 if C is None else len(C)
        me = 0 if E is None else len(E)
        key = (n, nb, mi, me)
        if key not in self._cache:
            sense = np.zeros(nb + mi + me, dtype=np.intc)
            sense[nb + mi:] = 5
            self._cache[key] = (np.zeros((0, n)), sense)
        A, sense = self._cache[key]
        if mi or me:
            A = np.vstack([m for m in (C, E) if m is not None])
        upper = [v for v in (ub, u, f) if v is not None]
        lower = [v for v in (lb, l, f) if v is not None]
        upper = upper[0] if len(upper) == 1 else np.concatenate(upper) if upper else np.zeros(0)
        lower = lower[0] if len(lower) == 1 else np.concatenate(lower) if lower else np.zeros(0)
        return self._solve(H, g, A, upper, lower, sense)


    def solve_stacked(self, H, g, lb, ub, mi, A, lower, upper):
        """The same with the rows given as one block: ``lower <= A x <= upper``, its first
        ``mi`` rows inequalities, the others equalities (lower = upper)."""
        n, m = len(g), len(A)
        if m > mi:
            x = self.eliminated(H, g, lb, ub, A[:mi], lower[:mi], upper[:mi], A[mi:], lower[mi:])
            if x is not None:
                return x
        key = ("stacked", n, mi, m)
        if key not in self._cache:
            sense = np.zeros(n + m, dtype=np.intc)
            sense[n + mi:] = 5
            self._cache[key] = sense
        return self._solve(H, g, A, np.concatenate((ub, upper)), np.concatenate((lb, lower)),
                           self._cache[key])


class ProxsuiteBackend:
    """proxqp dense. One solver object per problem shape lives across ticks, warm-started
    from its previous primal and dual solution."""

    name = "proxsuite"

    def __init__(self, eps: float = 1e-9):
        import proxsuite

        self._proxqp = proxsuite.proxqp
        self._eps = eps
        self._solvers = {}  # (n, n_in, box) -> [QP, ready]

    def solve(self, H, g, lb=None, ub=None, C=None, l=None, u=None, E=None, f=None):
        n, box = len(g), lb is not None
        n_in, n_eq = (0 if C is None else len(C)), (0 if E is None else len(E))
        key = (n, n_eq, n_in, box)
        entry = self._solvers.get(key)
        if entry is None:
            qp = self._proxqp.dense.QP(n, n_eq, n_in, box)
            qp.settings.eps_abs = self._eps
            qp.settings.eps_rel = 0.0
            # Warm-started from the last tick, proxqp can stop after one iteration with tiny
            # residuals but a wrong active bound (seen: 2e-5 rad off, 0.1 % of the cost);
            # the duality gap catches it, for two more iterations. The gap is in cost units,
            # and a tick's cost is small (1e-6 on a 5 ms panda tick): at eps it let a row
            # stay 4e-9 short of active, the step 2.5e-6 rad off daqp's.
            qp.settings.check_duality_gap = True
            qp.settings.eps_duality_gap_abs = 1e-3 * self._eps
            qp.settings.eps_duality_gap_rel = 0.0
            qp.settings.verbose = False
            entry = self._solvers[key] = [qp, False]
        qp, ready = entry
        guess = self._proxqp.InitialGuess
        args = (H, g, E, f, C, l, u) + ((lb, ub) if box else ())
        if not ready:
            # Warm start needs a previous result: asking for it on a fresh object segfaults.
            qp.settings.initial_guess = guess.NO_INITIAL_GUESS
            qp.init(*args)
        else:
            qp.update(*args)
        qp.solve()
        entry[1] = qp.results.info.status == self._proxqp.QPSolverOutput.PROXQP_SOLVED
        if not entry[1]:
            return None  # and start cold next time
        qp.settings.initial_guess = guess.WARM_START_WITH_PREVIOUS_RESULT
        return qp.results.x


class QpsolversBackend:
    """Any solver qpsolvers knows, by name (``quadprog``, ``osqp``, ``clarabel``, ...)."""

    def __init__(self, solver: str):
        import qpsolvers

        if not isinstance(solver, str):
            raise WbikError(f"a QP back end is named by a string, got {shorten(solver)}")
        if solver not in qpsolvers.available_solvers:
            raise UnknownNameError("QP solver", solver,
                                   ["daqp", "proxsuite", *qpsolvers.available_solvers],
                                   " (installed for qpsolvers)")
        self.name = solver
        self._solve_qp = qpsolvers.solve_qp
        self._errors = qpsolvers.QPError

    def solve(self, H, g, lb=None, ub=None, C=None, l=None, u=None, E=None, f=None):
        G = h = None
        if C is not None:  # l <= C x <= u as two one-sided blocks, dropping infinite sides
            up, lo = u < INF / 2, l > -INF / 2
            G = np.vstack([C[up], -C[lo]])
            h = np.concatenate([u[up], -l[lo]])
        try:
            return self._solve_qp(H, g, G, h, E, f, lb=lb, ub=ub, solver=self.name)
        except self._errors as exc:  # (ProblemError, SolverError: not a user's traceback)
            raise QPFailure(f"{self.name}: {clip(exc)}") from None


def make_backend(name: str, **options):
    """A back end by name: ``daqp``, ``proxsuite`` or any name of qpsolvers."""
    if not isinstance(name, str):
        raise WbikError(f"a QP back end is named by a string, got {shorten(name)}")
    if name == "daqp":
        return DaqpBackend(**options)
    if name in ("proxsuite", "proxqp"):
        return ProxsuiteBackend(**options)
    return QpsolversBackend(name)
