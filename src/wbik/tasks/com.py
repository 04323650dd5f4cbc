"""ComTask: the robot's centre of mass."""

from __future__ import annotations

import numpy as np

from ..robot import Robot
from .base import Task
from .position import as_vector3


class ComTask(Task):
    """Drive the CoM c(q) = sum_i m_i p_i / M to a world target c*.

    Residual e = c - c* in world axes (m); Jacobian the CoM Jacobian, world axes.
    """

    dim = 3

    def __init__(self, robot: Robot, weight=1.0, gain: float = 1.0, priority: int = 0,
                 name: str = "com"):
        super().__init__(name, weight, gain, priority)
        self.target = np.zeros(3)

    def set_target(self, position) -> None:
        self.target = as_vector3(position, "CoM target")

    def set_target_from_configuration(self, conf) -> None:
        self.target = conf.com().copy()

    def compute(self, conf, e, J):
        e[:] = conf.com() - self.target
        J[:] = conf.com_jacobian()
