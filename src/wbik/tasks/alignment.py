"""Alignment tasks (scalar): 1 = aligned, -1 = anti-aligned, 0 = orthogonal."""

from __future__ import annotations

import numpy as np

from ..errors import WbikError, number
from ..robot import Robot
from .base import Task, as_robot, as_unit
from .kinematics import vector


def _as_value(value) -> float:
    value = number(value, "an alignment target (a cosine)")
    if not -1.0 <= value <= 1.0:
        raise WbikError(f"an alignment target is a cosine in [-1, 1], got {value}")
    return value


class AlignmentTask(Task):
    """phi = v*^T R_i v: alignment of a link vector with a world reference v*.

    Residual e = phi - phi* (default phi* = 1, aligned). Jacobian (seeds) v*^T J_vec =
    (R_i v x v*)^T J_ang (world-aligned).
    """

    dim = 1

    def __init__(self, robot: Robot, frame: str, vector=(0, 0, 1), reference=(0, 0, 1),
                 weight=1.0, gain: float = 1.0, priority: int = 0, name: str | None = None):
        self.robot = as_robot(robot)
        self.frame, self.frame_id = frame, robot.frame_id(frame)
        self.vector = as_unit(vector, "vector")
        self.reference = as_unit(reference, "reference")
        super().__init__(name or f"{frame}_alignment", weight, gain, priority)
        self.target = 1.0

    def value(self, conf) -> float:
        return float(self.reference @ conf.frame_pose(self.frame_id).rotation @ self.vector)

    def set_target(self, value) -> None:
        self.target = _as_value(value)

    def _target_from(self, conf) -> None:
        self.target = self.value(conf)

    def compute(self, conf, e, J):
        Rv, _, Jw = vector(conf, self.frame_id, self.vector)
        e[0] = self.reference @ Rv - self.target
        J[0] = np.cross(Rv, self.reference) @ Jw


class RelativeAlignmentTask(Task):
    """phi = (R_j w)^T (R_i v): alignment of a vector on link i with a vector on link j.

    Residual e = phi - phi* (default 1). Jacobian (seeds) (R_j w)^T J_vec,i +
    (R_i v)^T J_vec,j = (R_i v x R_j w)^T (J_ang,i - J_ang,j).
    """

    dim = 1

    def __init__(self, robot: Robot, frame: str, other: str, vector=(0, 0, 1),
                 other_vector=(0, 0, 1), weight=1.0, gain: float = 1.0, priority: int = 0,
                 name: str | None = None):
        self.robot = as_robot(robot)
        self.frame, self.frame_id = frame, robot.frame_id(frame)
        self.other, self.other_id = other, robot.frame_id(other)
        self.vector = as_unit(vector, "vector")
        self.other_vector = as_unit(other_vector, "other_vector")
        super().__init__(name or f"{frame}_{other}_alignment", weight, gain, priority)
        self.target = 1.0

    def value(self, conf) -> float:
        a = conf.frame_pose(self.frame_id).rotation @ self.vector
        b = conf.frame_pose(self.other_id).rotation @ self.other_vector
        return float(a @ b)

    def set_target(self, value) -> None:
        self.target = _as_value(value)

    def _target_from(self, conf) -> None:
        self.target = self.value(conf)

    def compute(self, conf, e, J):
        a, _, Jw_i = vector(conf, self.frame_id, self.vector)
        b, _, Jw_j = vector(conf, self.other_id, self.other_vector)
        e[0] = a @ b - self.target
        J[0] = np.cross(a, b) @ (Jw_i - Jw_j)
