"""The weighted solver: all tasks in one QP per tick."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..configuration import Configuration
from ..errors import WbikError
from ..stack import Stack
from .backends import make_backend

DEFAULT_BACKEND = "daqp"


@dataclass
class StepReport:
    """What the last solve did: ``ok`` False means the QP failed and the step is zero."""

    ok: bool = True
    status: str = "solved"
    solve_time: float = 0.0  # seconds spent building and solving the QP


class WeightedSolver:
    """One QP per tick over the step dq (see ``Stack``); bounds always hold on the result.

    A failed solve (or a non-finite solution) is reported in ``report`` and ``failures`` and
    yields a zero step, so the caller never receives NaN.
    """

    def __init__(self, stack: Stack, backend: str = DEFAULT_BACKEND, **backend_options):
        self.stack = stack
        self.backend = make_backend(backend, stack.nv, **backend_options)
        self.report = StepReport()
        self.failures = 0
        self._zero = np.zeros(stack.nv)

    def solve(self, conf: Configuration, dt: float) -> np.ndarray:
        """The step dq (tangent space, length nv) for one tick of length dt."""
        if not dt > 0:
            raise WbikError(f"dt must be > 0, got {dt}")
        t0 = time.perf_counter()
        qp = self.stack.build(conf, dt)
        try:
            x = self.backend.solve(qp)
        except (ValueError, RuntimeError, ArithmeticError) as exc:  # solver-side breakdown
            x, status = None, f"failed: {exc}"
        else:
            status = "solved" if x is not None else "failed"
        if x is None or not math.isfinite(x.sum()):
            self.failures += 1
            self.report = StepReport(False, status if x is None else "failed: non-finite",
                                     time.perf_counter() - t0)
            return self._zero.copy()
        # Solver tolerances let x creep ~1e-6 past a bound: project onto the box.
        dq = np.minimum(np.maximum(x, qp.lb), qp.ub)
        self.report = StepReport(True, "solved", time.perf_counter() - t0)
        return dq
