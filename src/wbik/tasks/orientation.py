"""OrientationTask: the rotation of a frame, as an SO(3) log error (never Euler angles)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import array
from ..robot import Robot
from .base import Task, as_robot
from .frame import as_matrix, as_rotation


class OrientationTask(Task):
    """Drive frame F's rotation R_F to a target R*.

    Residual e = log3(R*^T R_F): the rotation vector (rad) from the target to the frame, in
    the target's (equally the frame's) axes. Jacobian J = Jlog3(R*^T R_F) J_F^local[3:].
    """

    dim = 3

    def __init__(self, robot: Robot, frame: str, weight=1.0, gain: float = 1.0,
                 priority: int = 0, name: str | None = None):
        self.robot = as_robot(robot)
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        super().__init__(name or frame, weight, gain, priority)
        self.target = np.eye(3)

    def set_target(self, rotation) -> None:
        """A 3x3 rotation matrix or a quaternion (w, x, y, z)."""
        r = array(rotation, "target rotation (a 3x3 rotation matrix or a quaternion w, x, "
                  "y, z)")
        self.target = as_matrix(r) if r.shape == (3, 3) else as_rotation(r)

    def _target_from(self, conf) -> None:
        self.target = conf.frame_pose(self.frame_id).rotation.copy()

    def compute(self, conf, e, J):
        error = self.target.T @ conf.frame_pose(self.frame_id).rotation
        e[:] = pin.log3(error)
        np.matmul(pin.Jlog3(error), conf.frame_jacobian(self.frame_id)[3:], out=J)
