"""VectorTask: a vector attached to a link (e.g. a tool axis), in world coordinates."""

from __future__ import annotations

import numpy as np

from ..robot import Robot
from .base import Task, as_robot, as_unit
from .kinematics import vector


class VectorTask(Task):
    """Drive phi = R_F v (v in frame F's axes) to a world vector v*.

    Residual e = R_F v - v* (world axes); Jacobian -[R_F v]_x J_ang (world-aligned).
    """

    dim = 3

    def __init__(self, robot: Robot, frame: str, vector=(0.0, 0.0, 1.0), weight=1.0,
                 gain: float = 1.0, priority: int = 0, name: str | None = None):
        self.robot = as_robot(robot)
        self.frame, self.frame_id = frame, robot.frame_id(frame)
        self.vector = as_unit(vector, "vector")
        super().__init__(name or f"{frame}_vector", weight, gain, priority)
        self.target = self.vector.copy()

    def value(self, conf) -> np.ndarray:
        return conf.frame_pose(self.frame_id).rotation @ self.vector

    def set_target(self, direction) -> None:
        """A world direction; it is normalised (the attached vector is a unit vector)."""
        self.target = as_unit(direction, "target direction")

    def _target_from(self, conf) -> None:
        self.target = self.value(conf).copy()

    def compute(self, conf, e, J):
        Rv, Jv, _ = vector(conf, self.frame_id, self.vector)
        e[:] = Rv - self.target
        J[:] = Jv
