"""PositionTask: a point attached to a link, in world coordinates."""

from __future__ import annotations

import numpy as np

from ..robot import Robot
from .base import Task, as_robot, as_vector3
from .kinematics import point


class PositionTask(Task):
    """Drive the point p = T_F v (offset v in frame F's axes) to a world target p*.

    Residual e = p - p* in world axes (m). Jacobian (the seeds' a_k x (p - p_k) columns)
    J = J_lin - [R v]_x J_ang, from F's Jacobian in world-aligned axes.
    """

    dim = 3

    def __init__(self, robot: Robot, frame: str, offset=(0.0, 0.0, 0.0), weight=1.0,
                 gain: float = 1.0, priority: int = 0, name: str | None = None):
        self.robot = as_robot(robot)
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        self.offset = as_vector3(offset, "offset")
        super().__init__(name or frame, weight, gain, priority)
        self.target = np.zeros(3)

    def point(self, conf) -> np.ndarray:
        pose = conf.frame_pose(self.frame_id)
        return pose.translation + pose.rotation @ self.offset

    def set_target(self, position) -> None:
        self.target = as_vector3(position, "target position")

    def _target_from(self, conf) -> None:
        self.target = self.point(conf).copy()

    def compute(self, conf, e, J):
        p, Jp, _ = point(conf, self.frame_id, self.offset)
        e[:] = p - self.target
        J[:] = Jp
