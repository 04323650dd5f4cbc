"""RelativeVectorTask: a vector attached to link i seen in the frame of link j."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..robot import Robot
from .base import Task, as_robot, as_unit
from .kinematics import vector


class RelativeVectorTask(Task):
    """phi = R_j^T R_i v: the seeds' relative vector.

    Residual e = phi - phi* in frame j's axes. Jacobian (seeds)
    J = R_j^T [J_vec,i - A_j x R_i v] = R_j^T [R_i v]_x (J_ang,j - J_ang,i).
    """

    dim = 3

    def __init__(self, robot: Robot, frame: str, reference: str, vector=(0, 0, 1), weight=1.0,
                 gain: float = 1.0, priority: int = 0, name: str | None = None):
        self.robot = as_robot(robot)
        self.frame, self.frame_id = frame, robot.frame_id(frame)
        self.reference, self.reference_id = reference, robot.frame_id(reference)
        self.vector = as_unit(vector, "vector")
        super().__init__(name or f"{frame}_vector_in_{reference}", weight, gain, priority)
        self.target = self.vector.copy()

    def value(self, conf) -> np.ndarray:
        R_j = conf.frame_pose(self.reference_id).rotation
        return R_j.T @ conf.frame_pose(self.frame_id).rotation @ self.vector

    def set_target(self, direction) -> None:
        self.target = as_unit(direction, "target direction (in the reference frame)")

    def _target_from(self, conf) -> None:
        self.target = self.value(conf).copy()

    def compute(self, conf, e, J):
        Rv, _, Jw_i = vector(conf, self.frame_id, self.vector)
        _, _, Jw_j = vector(conf, self.reference_id, self.vector)
        R_j = conf.frame_pose(self.reference_id).rotation
        e[:] = R_j.T @ Rv - self.target
        J[:] = R_j.T @ pin.skew(Rv) @ (Jw_j - Jw_i)
