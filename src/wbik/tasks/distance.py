"""DistanceTask: keep two points (on two links) at a given distance."""

from __future__ import annotations

import numpy as np

from ..errors import number
from ..robot import Robot
from .base import Task, as_robot, as_vector3
from .kinematics import point


class DistanceTask(Task):
    """Residual e = ||p_a - p_b|| - d (m); Jacobian u^T (J_a - J_b), u = (p_a - p_b) / ||.||.

    Undefined when the points coincide (the direction is lost): there the Jacobian row is 0.
    """

    dim = 1

    def __init__(self, robot: Robot, frame: str, other: str, offset=(0, 0, 0),
                 other_offset=(0, 0, 0), distance: float = 0.1, weight=1.0, gain: float = 1.0,
                 priority: int = 0, name: str | None = None):
        self.robot = as_robot(robot)
        self.frame, self.frame_id = frame, robot.frame_id(frame)
        self.other, self.other_id = other, robot.frame_id(other)
        self.offset = as_vector3(offset, "offset")
        self.other_offset = as_vector3(other_offset, "other_offset")
        super().__init__(name or f"{frame}_{other}_distance", weight, gain, priority)
        self.set_target(distance)

    def value(self, conf) -> float:
        a = point(conf, self.frame_id, self.offset)[0]
        b = point(conf, self.other_id, self.other_offset)[0]
        return float(np.linalg.norm(a - b))

    def set_target(self, distance: float) -> None:
        self.target = number(distance, "a distance (m)", low=0.0)

    def _target_from(self, conf) -> None:
        self.target = self.value(conf)

    def compute(self, conf, e, J):
        a, Ja, _ = point(conf, self.frame_id, self.offset)
        b, Jb, _ = point(conf, self.other_id, self.other_offset)
        d = a - b
        n = np.linalg.norm(d)
        e[0] = n - self.target
        J[0] = (d / n) @ (Ja - Jb) if n > 1e-12 else 0.0
