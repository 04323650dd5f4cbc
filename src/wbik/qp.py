"""The QP of one tick, as plain arrays, and the bound convention shared by the back ends."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

INF = 1e20  # a bound at or beyond +-INF is "no bound" for every back end


@dataclass
class QP:
    """The problem of one tick, inspectable and solvable by any QP solver.

    Arrays are owned by the stack and overwritten at the next ``build``; copy to keep them.
    ``rows`` maps each task with a dense Jacobian to its rows of A and b; ``diagonal`` maps
    each identity-selection task (posture, damping) to the velocity indices it weighs.
    """

    H: np.ndarray
    g: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    A: np.ndarray
    b: np.ndarray
    rows: dict[str, slice] = field(default_factory=dict)
    diagonal: dict[str, np.ndarray] = field(default_factory=dict)
