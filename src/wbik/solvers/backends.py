"""QP back ends for a box-constrained QP: daqp, proxsuite (kept and warm-started), qpsolvers.

Each back end solves ``min 1/2 x^T H x + g^T x  s.t.  lb <= x <= ub`` and returns x, or None
when the solve failed (never NaN).
"""

from __future__ import annotations

import numpy as np

from ..errors import UnknownNameError
from ..stack import QP


class DaqpBackend:
    """daqp's dual active-set method; bounds are passed as simple bounds."""

    name = "daqp"

    def __init__(self, nv: int, eps: float = 1e-10):
        import daqp

        self._solve = daqp.solve
        self._A = np.zeros((0, nv))
        self._sense = np.zeros(nv, dtype=np.intc)
        self._settings = {"primal_tol": eps}

    def solve(self, qp: QP):
        x, _, exitflag, _ = self._solve(qp.H, qp.g, self._A, qp.ub, qp.lb, self._sense,
                                        **self._settings)
        return x if exitflag > 0 else None


class ProxsuiteBackend:
    """proxqp dense with box constraints; the solver object lives across ticks, warm-started
    from the previous tick's primal and dual solution."""

    name = "proxsuite"

    def __init__(self, nv: int, eps: float = 1e-9):
        import proxsuite

        self._proxqp = proxsuite.proxqp
        self._qp = proxsuite.proxqp.dense.QP(nv, 0, 0, True)
        self._qp.settings.eps_abs = eps
        self._qp.settings.eps_rel = 0.0
        self._qp.settings.verbose = False
        self._ready = False

    def solve(self, qp: QP):
        s, guess = self._qp, self._proxqp.InitialGuess
        if not self._ready:
            # Warm start needs a previous result: asking for it on a fresh object segfaults.
            s.settings.initial_guess = guess.NO_INITIAL_GUESS
            s.init(qp.H, qp.g, None, None, None, None, None, qp.lb, qp.ub)
        else:
            s.update(qp.H, qp.g, None, None, None, None, None, qp.lb, qp.ub)
        s.solve()
        self._ready = s.results.info.status == self._proxqp.QPSolverOutput.PROXQP_SOLVED
        if not self._ready:
            return None  # and start cold next time
        s.settings.initial_guess = guess.WARM_START_WITH_PREVIOUS_RESULT
        return s.results.x


class QpsolversBackend:
    """Any solver qpsolvers knows, by name (``quadprog``, ``osqp``, ``clarabel``, ...)."""

    def __init__(self, nv: int, solver: str):
        import qpsolvers

        if solver not in qpsolvers.available_solvers:
            raise UnknownNameError("QP solver (installed in qpsolvers)", solver,
                                   ["daqp", "proxsuite", *qpsolvers.available_solvers])
        self.name = solver
        self._solve_qp = qpsolvers.solve_qp

    def solve(self, qp: QP):
        return self._solve_qp(qp.H, qp.g, lb=qp.lb, ub=qp.ub, solver=self.name)


def make_backend(name: str, nv: int, **options):
    """A back end by name: ``daqp``, ``proxsuite`` or any name of qpsolvers."""
    if name == "daqp":
        return DaqpBackend(nv, **options)
    if name in ("proxsuite", "proxqp"):
        return ProxsuiteBackend(nv, **options)
    return QpsolversBackend(nv, name)
