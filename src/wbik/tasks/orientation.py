"""OrientationTask: the rotation of a frame, as an SO(3) log error (never Euler angles)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import WbikError
from ..robot import Robot
from .base import Task
from .frame import as_rotation


class OrientationTask(Task):
    """Drive frame F's rotation R_F to a target R*.

    Residual e = log3(R*^T R_F): the rotation vector (rad) from the target to the frame, in
    the target's (equally the frame's) axes. Jacobian J = Jlog3(R*^T R_F) J_F^local[3:].
    """

    dim = 3

    def __init__(self, robot: Robot, frame: str, weight=1.0, gain: float = 1.0,
                 priority: int = 0, name: str | None = None):
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        super().__init__(name or frame, weight, gain, priority)
        self.target = np.eye(3)

    def set_target(self, rotation) -> None:
        """A 3x3 rotation matrix or a quaternion (w, x, y, z)."""
        r = np.asarray(rotation, dtype=float)
        if r.shape == (3, 3):
            if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
                raise WbikError("target rotation matrix is not orthonormal")
            self.target = r.copy()
        else:
            self.target = as_rotation(r)

    def set_target_from_configuration(self, conf) -> None:
        self.target = conf.frame_pose(self.frame_id).rotation.copy()

    def compute(self, conf, e, J):
        error = self.target.T @ conf.frame_pose(self.frame_id).rotation
        e[:] = pin.log3(error)
        np.matmul(pin.Jlog3(error), conf.frame_jacobian(self.frame_id)[3:], out=J)
