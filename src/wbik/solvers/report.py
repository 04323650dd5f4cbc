"""What a solve did, per priority level: residual, active bounds, slack, status."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..qp import INF


@dataclass
class LevelReport:
    """One priority level after the solve.

    residual: ||A_k dq + b_k|| of the level's weighted rows at the returned step.
    active: velocity indices whose bound (position or velocity limit) holds with equality.
    slack: how much solving this level changed what the higher levels had achieved,
        max |A_j (dq_k - dq_j)| over j < k (zero up to round-off when the hierarchy holds).
    freedom: dimensions left to this level by the levels above it.
    relaxed: constraint rows (by label) that could not all hold and were relaxed, with how
        far the step violates each (the row's units per tick; metres for a collision pair).
    """

    priority: int
    residual: float = 0.0
    active: list[int] = field(default_factory=list)
    slack: float = 0.0
    freedom: int = -1
    status: str = "solved"
    relaxed: dict[str, float] = field(default_factory=dict)


@dataclass
class StepReport:
    """The last solve: ``ok`` False means it failed and the step is zero."""

    ok: bool = True
    status: str = "solved"
    solve_time: float = 0.0  # s, building and solving (with the integration: see step)
    relaxed: dict[str, float] = field(default_factory=dict)  # see LevelReport.relaxed
    step_fraction: float = 1.0  # < 1: the constraints shortened the step (Stack.finish_step)
    levels: list[LevelReport] = field(default_factory=list)


def active_bounds(x: np.ndarray, lb: np.ndarray, ub: np.ndarray, tol: float = 1e-9) -> list[int]:
    """Indices where x sits on a finite bound."""
    on = ((x - lb <= tol) & (lb > -INF / 2)) | ((ub - x <= tol) & (ub < INF / 2))
    return np.flatnonzero(on).tolist()
