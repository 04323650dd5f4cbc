"""Task: a soft objective on the step dq, ``weight * ||J dq + gain * e||^2``.

Each task supplies its residual e(q) (zero when the task is achieved) and its Jacobian
J = de/dq with respect to the tangent step dq (q (+) dq), both written into arrays the stack
preallocates. A step that follows the task exactly gives J dq = -gain * e.
"""

from __future__ import annotations

import numpy as np

from ..configuration import Configuration
from ..errors import WbikError


def as_weight(value, dim: int, what: str = "weight") -> np.ndarray:
    """A scalar or per-axis weight as a vector of length dim (precision rho of the seeds)."""
    w = np.array(value, dtype=float).reshape(-1)
    if w.size == 1:
        w = np.full(dim, w[0])
    if w.size != dim:
        raise WbikError(f"{what} must be a number or {dim} numbers, got {w.size}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise WbikError(f"{what} must be finite and >= 0, got {w.tolist()}")
    return w


def as_vector3(value, what: str) -> np.ndarray:
    v = np.array(value, dtype=float).reshape(-1)
    if v.size != 3 or not np.all(np.isfinite(v)):
        raise WbikError(f"{what} must be 3 finite numbers, got {np.asarray(value).tolist()}")
    return v


def as_unit(value, what: str) -> np.ndarray:
    v = as_vector3(value, what)
    n = np.linalg.norm(v)
    if n < 1e-9:
        raise WbikError(f"{what} must not be the zero vector")
    return v / n


def check_unique_names(tasks) -> None:
    """Tasks are reported (errors, residuals) by name: two with one name would hide one."""
    names = [t.name for t in tasks]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise WbikError(f"task names must be unique; repeated: {', '.join(dup)} "
                        "(give each task its own name)")


class Task:
    """Base class. Subclasses set ``dim`` and implement ``compute(conf, e, J)``.

    weight: precision per residual row (the seeds' rho; enters the objective as is, so a
        Pink cost c corresponds to weight c**2). gain: fraction of the residual removed per
        tick, in (0, 1]. priority: level in a hierarchy, 0 = highest.
    """

    dim: int = 0
    # Velocity indices when J is a selection of the identity (posture, damping); the stack
    # then adds the weights to H's diagonal instead of stacking rows. None: J is dense.
    selection: np.ndarray | None = None

    def __init__(self, name: str, weight=1.0, gain: float = 1.0, priority: int = 0):
        self.name = name
        self.weight = as_weight(weight, self.dim, f"task {name!r} weight")
        if not 0.0 < float(gain) <= 1.0:
            raise WbikError(f"task {name!r} gain must be in (0, 1], got {gain}")
        self.gain = float(gain)
        self.priority = int(priority)
        # The target's velocity in residual coordinates (per second), set by a motion for the
        # end of the tick: the step then follows J dq = -gain e + (1 - gain) dt feedforward
        # (the feedback covers the gain's share of the target's motion). None: still target.
        self.feedforward: np.ndarray | None = None

    def compute(self, conf: Configuration, e: np.ndarray, J: np.ndarray | None) -> None:
        """Write the residual e (dim) and its Jacobian J (dim x nv) at conf.

        For a selection task J may be None: only e is needed then.
        """
        raise NotImplementedError

    @property
    def frame_ids(self) -> list[int]:
        """The frames whose placement the task reads (frame, reference, other)."""
        return [getattr(self, a) for a in ("frame_id", "reference_id", "other_id")
                if hasattr(self, a)]

    def evaluate(self, conf: Configuration) -> tuple[np.ndarray, np.ndarray]:
        """Residual and Jacobian as new arrays (for tests and scripts, not the hot path)."""
        e = np.zeros(self.dim)
        J = np.zeros((self.dim, conf.model.nv))
        self.compute(conf, e, J)
        return e, J

    def errors(self, conf: Configuration) -> dict[str, float]:
        """Norms of the residual in the task's units, for summaries."""
        return {"error": float(np.linalg.norm(self.evaluate(conf)[0]))}

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, dim={self.dim}, priority={self.priority})"
