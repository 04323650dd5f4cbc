"""LookAtTask: a link axis pointing at a world point (a camera, a head, a torch)."""

from __future__ import annotations

import numpy as np

from ..robot import Robot
from .base import Task, as_robot, as_unit, as_vector3
from .kinematics import point, vector


class LookAtTask(Task):
    """Point the axis R_F v (v in F's axes) from the frame's origin o at a world point p*.

    Residual e = R_F v - u with u = (p* - o) / ||p* - o|| (world axes, zero when looking at
    p*). Jacobian -[R_F v]_x J_ang + (I - u u^T) J_o / ||p* - o||: the axis turns with the
    link, and the line of sight turns as the origin moves.
    """

    dim = 3

    def __init__(self, robot: Robot, frame: str, axis=(1, 0, 0), offset=(0, 0, 0), weight=1.0,
                 gain: float = 1.0, priority: int = 0, name: str | None = None):
        self.robot = as_robot(robot)
        self.frame, self.frame_id = frame, robot.frame_id(frame)
        self.axis = as_unit(axis, "axis")
        self.offset = as_vector3(offset, "offset")  # the eye, in F's axes
        super().__init__(name or f"{frame}_look_at", weight, gain, priority)
        self.target = np.zeros(3)

    def set_target(self, position) -> None:
        self.target = as_vector3(position, "point to look at")

    def _target_from(self, conf) -> None:
        """Look at whatever the axis points at now, 1 m away."""
        o = point(conf, self.frame_id, self.offset)[0]
        self.target = o + conf.frame_pose(self.frame_id).rotation @ self.axis

    def compute(self, conf, e, J):
        o, Jo, _ = point(conf, self.frame_id, self.offset)
        Rv, Jv, _ = vector(conf, self.frame_id, self.axis)
        sight = self.target - o
        dist = np.linalg.norm(sight)
        u = sight / dist if dist > 1e-12 else Rv
        e[:] = Rv - u
        J[:] = Jv + (np.eye(3) - np.outer(u, u)) @ Jo / max(dist, 1e-12)

    def errors(self, conf):
        self.check_configuration(conf)
        o = point(conf, self.frame_id, self.offset)[0]
        Rv = conf.frame_pose(self.frame_id).rotation @ self.axis
        sight = self.target - o
        cos = float(Rv @ sight / max(np.linalg.norm(sight), 1e-12))
        return {"error": float(np.linalg.norm(self.evaluate(conf)[0])),
                "angle_error": float(np.arccos(np.clip(cos, -1.0, 1.0)))}
