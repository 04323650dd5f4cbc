"""The QP of one tick, as plain arrays, and the bound convention shared by the back ends."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

INF = 1e20  # a bound at or beyond +-INF is "no bound" for every back end


@dataclass
class ConstraintRows:
    """The general constraint rows of one tick: ``l <= C dq <= u`` and ``E dq = f``.

    Row counts may change from tick to tick (a collision pair comes within range). Rows whose
    ``relax_*`` flag is set may be relaxed, by the least violation, when they cannot all hold
    (see ``solvers.elastic``). ``sources`` are the constraints that gave the rows, in order:
    their ``labels`` (``constraint/what``) name each row for reports. ``stacked``, when set,
    is the same rows as one block for back ends that take them so: ``([C; E], [l; f],
    [u; f])``; ``keys``, when set, one identity per row of that block that stays with the row
    from tick to tick (a collision pair's row keeps its key while the pair is in range): the
    compiled kernel starts daqp from the rows active at the last tick by their keys.
    """

    C: np.ndarray
    l: np.ndarray
    u: np.ndarray
    E: np.ndarray
    f: np.ndarray
    relax_inequality: np.ndarray  # bool per row of C
    relax_equality: np.ndarray  # bool per row of E
    sources: tuple = ()
    stacked: tuple | None = None
    keys: np.ndarray | None = None

    @property
    def labels_inequality(self) -> list[str]:
        return [name for c in self.sources if c.kind == "inequality" for name in c.labels]

    @property
    def labels_equality(self) -> list[str]:
        return [name for c in self.sources if c.kind == "equality" for name in c.labels]


@dataclass
class QP:
    """The problem of one tick, inspectable and solvable by any QP solver.

        minimise 1/2 dq^T H dq + g^T dq   s.t.   lb <= dq <= ub,  l <= C dq <= u,  E dq = f

    Arrays are owned by the stack and overwritten at the next ``build``; copy to keep them.
    ``rows`` maps each task with a dense Jacobian to its rows of A and b; ``diagonal`` maps
    each identity-selection task (posture, damping) to the velocity indices it weighs;
    ``constraints`` holds the general rows (none when the stack has only boxes).
    """

    H: np.ndarray
    g: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    A: np.ndarray
    b: np.ndarray
    rows: dict[str, slice] = field(default_factory=dict)
    diagonal: dict[str, np.ndarray] = field(default_factory=dict)
    constraints: ConstraintRows | None = None
