"""Task: a soft objective on the step dq, ``weight * ||J dq + gain * e||^2``.

Each task supplies its residual e(q) (zero when the task is achieved) and its Jacobian
J = de/dq with respect to the tangent step dq (q (+) dq), both written into arrays the stack
preallocates. A step that follows the task exactly gives J dq = -gain * e.
"""

from __future__ import annotations

import numpy as np

from ..configuration import Configuration
from ..errors import LARGEST, WbikError, array, number, shorten
from ..robot import Robot

def as_weight(value, dim: int, what: str = "weight") -> np.ndarray:
    """A scalar or per-axis weight as a vector of length dim (precision rho of the seeds):
    finite, >= 0, at most wbik.errors.LARGEST."""
    if isinstance(value, (list, tuple, np.ndarray)):
        w = array(value, what).reshape(-1)
    else:
        w = np.array([number(value, what)])
    if w.size == 1:
        w = np.full(dim, w[0])
    if w.size != dim:
        raise WbikError(f"{what} must be a number or {dim} numbers, got {w.size}")
    if np.any(w < 0):
        raise WbikError(f"{what} must be >= 0, got {shorten(w.tolist())}")
    return w


def as_vector3(value, what: str) -> np.ndarray:
    """3 finite numbers of magnitude at most LARGEST, as a new float array."""
    v = array(value, what).reshape(-1)
    if v.size != 3:
        raise WbikError(f"{what} must be 3 finite numbers, got {shorten(value)}")
    return v


def as_robot(robot) -> Robot:
    """The robot a task is built on: a wbik.Robot (``wbik.load_robot``)."""
    if not isinstance(robot, Robot):
        raise WbikError(f"a task needs a wbik.Robot (wbik.load_robot), got {shorten(robot)}")
    return robot


def as_gain(value, what: str = "gain") -> float:
    """A gain: the fraction of the residual removed per tick, in (0, 1]."""
    return number(value, what, low=0.0, low_open=True, high=1.0)


def as_priority(value, what: str = "priority") -> int:
    """A priority level: an integer >= 0 (0 = highest)."""
    return number(value, what, low=0, high=LARGEST, integer=True)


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
        if not isinstance(name, str) or not name:
            raise WbikError(f"a task name must be a non-empty string, got {shorten(name)}")
        self.name = name
        self.weight = as_weight(weight, self.dim, f"task {shorten(name)} weight")
        self.gain = as_gain(gain, f"task {shorten(name)} gain")
        self.priority = as_priority(priority, f"task {shorten(name)} priority")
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

    def check_configuration(self, conf) -> None:
        """A WbikError unless conf is a Configuration of the robot the task was built on
        (or of one loaded alike): another robot's frames and joints are other ones."""
        if not isinstance(conf, Configuration):
            raise WbikError(f"task {shorten(self.name)} needs a wbik.Configuration, got "
                            f"{shorten(conf)}")
        robot = getattr(self, "robot", None)
        if robot is not None and conf.robot is not robot and \
                conf.robot is not self.__dict__.get("_alike"):
            same = getattr(robot, "same_model", None)
            if same is None or not same(conf.robot):
                raise WbikError(f"task {shorten(self.name)} was built on robot "
                                f"{robot.name!r}, the configuration is of robot "
                                f"{conf.robot.name!r}: build the task on the robot it is "
                                "evaluated with")
            self._alike = conf.robot  # (one loaded alike: checked once)

    def evaluate(self, conf: Configuration) -> tuple[np.ndarray, np.ndarray]:
        """Residual and Jacobian as new arrays (for tests and scripts, not the hot path)."""
        self.check_configuration(conf)
        e = np.zeros(self.dim)
        J = np.zeros((self.dim, conf.model.nv))
        self.compute(conf, e, J)
        return e, J

    def errors(self, conf: Configuration) -> dict[str, float]:
        """Norms of the residual in the task's units, for summaries."""
        return {"error": float(np.linalg.norm(self.evaluate(conf)[0]))}

    def set_target_from_configuration(self, conf: Configuration) -> None:
        """Hold the task where it is at conf (subclasses: ``_target_from``)."""
        self.check_configuration(conf)
        self._target_from(conf)

    def _target_from(self, conf: Configuration) -> None:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, dim={self.dim}, priority={self.priority})"
