"""DampingTask: penalises the step itself, ||dq||^2 (Levenberg-Marquardt style damping)."""

from __future__ import annotations

import numpy as np

from ..robot import Robot
from .base import Task


class DampingTask(Task):
    """Residual e = 0 and J = I (nv): the cost is weight * ||dq||^2, whatever the gain."""

    def __init__(self, robot: Robot, weight=1e-6, priority: int = 0, name: str = "damping"):
        self.dim = robot.nv
        self.selection = np.arange(robot.nv)
        self.selection_index = slice(0, robot.nv)
        super().__init__(name, weight, 1.0, priority)
        self._identity = np.eye(robot.nv)

    def set_target(self, *_):
        raise TypeError("a damping task has no target")

    def set_target_from_configuration(self, conf) -> None:
        pass

    def compute(self, conf, e, J):
        e[:] = 0.0
        if J is not None:
            J[:] = self._identity
