"""RelativePositionTask: a point on link i seen in the frame of link j."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..robot import Robot
from .base import Task, as_robot, as_vector3
from .kinematics import point


class RelativePositionTask(Task):
    """phi = R_j^T (p_i - p_j), p_i = T_i v, p_j = T_j w: the seeds' relative position.

    Residual e = phi - phi* in frame j's axes (m). Jacobian (seeds)
    J = R_j^T [J_i - J_j - A_j x (p_i - p_j)] = R_j^T [J_i - J_j + [p_i - p_j]_x J_ang,j].
    """

    dim = 3

    def __init__(self, robot: Robot, frame: str, reference: str, offset=(0, 0, 0),
                 reference_offset=(0, 0, 0), weight=1.0, gain: float = 1.0,
                 priority: int = 0, name: str | None = None):
        self.robot = as_robot(robot)
        self.frame, self.frame_id = frame, robot.frame_id(frame)
        self.reference, self.reference_id = reference, robot.frame_id(reference)
        self.offset = as_vector3(offset, "offset")
        self.reference_offset = as_vector3(reference_offset, "reference_offset")
        super().__init__(name or f"{frame}_in_{reference}", weight, gain, priority)
        self.target = np.zeros(3)

    def _parts(self, conf):
        p_i, J_i, _ = point(conf, self.frame_id, self.offset)
        p_j, J_j, Jw_j = point(conf, self.reference_id, self.reference_offset)
        R_j = conf.frame_pose(self.reference_id).rotation
        return p_i - p_j, J_i, J_j, Jw_j, R_j

    def value(self, conf) -> np.ndarray:
        d, _, _, _, R_j = self._parts(conf)
        return R_j.T @ d

    def set_target(self, position) -> None:
        self.target = as_vector3(position, "target position (in the reference frame)")

    def _target_from(self, conf) -> None:
        self.target = self.value(conf).copy()

    def compute(self, conf, e, J):
        d, J_i, J_j, Jw_j, R_j = self._parts(conf)
        e[:] = R_j.T @ d - self.target
        J[:] = R_j.T @ (J_i - J_j + pin.skew(d) @ Jw_j)
