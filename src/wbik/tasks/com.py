"""ComTask: the robot's centre of mass."""

from __future__ import annotations

import numpy as np

from ..errors import WbikError, shorten
from ..robot import Robot
from .base import Task, as_robot, as_vector3


_AXES = {"x": 0, "y": 1, "z": 2}


class ComTask(Task):
    """Drive the CoM c(q) = sum_i m_i p_i / M to a world target c*.

    Residual e = c - c* in world axes (m); Jacobian the CoM Jacobian, world axes.
    ``axes`` restricts it, e.g. "xy" for the CoM over the support only (then the target's
    other coordinates are ignored).
    """

    def __init__(self, robot: Robot, weight=1.0, gain: float = 1.0, priority: int = 0,
                 name: str = "com", axes: str = "xyz"):
        self.robot = as_robot(robot)
        if not isinstance(axes, str) or not axes or any(a not in _AXES for a in axes) \
                or len(set(axes)) != len(axes):
            raise WbikError(f"CoM axes must be letters of 'xyz', each once; got {shorten(axes)}")
        self.axes = [_AXES[a] for a in axes]
        self.dim = len(self.axes)
        super().__init__(name, weight, gain, priority)
        self.target = np.zeros(3)

    def set_target(self, position) -> None:
        self.target = as_vector3(position, "CoM target")

    def _target_from(self, conf) -> None:
        self.target = conf.com().copy()

    def compute(self, conf, e, J):
        e[:] = (conf.com() - self.target)[self.axes]
        J[:] = conf.com_jacobian()[self.axes]
