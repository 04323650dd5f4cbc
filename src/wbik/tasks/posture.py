"""PostureTask (the seeds' "homing"): the joint coordinates themselves."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import array
from ..robot import Robot, as_index
from .base import Task, as_robot


class PostureTask(Task):
    """Drive the joints to a posture q*.

    Residual e = q (-) q* (pin.difference, so continuous joints wrap), restricted to the
    joints that are not the floating or mobile base (``robot.base_v``): a posture says
    nothing about where the robot stands. Jacobian: the identity on those velocity
    coordinates (exact for one-dof and continuous joints).
    """

    def __init__(self, robot: Robot, weight=1.0, gain: float = 1.0, priority: int = 0,
                 name: str = "posture"):
        self.robot = as_robot(robot)
        self.model = robot.model
        start = robot.base_v.stop  # 6 (free flyer), 3 (mobile base) or 0
        self.selection = np.arange(start, robot.nv)
        self.selection_index = as_index(self.selection)
        self.dim = len(self.selection)
        super().__init__(name, weight, gain, priority)
        self._identity = np.eye(robot.nv)[self.selection]
        self.target = robot.q0

    def set_target(self, q) -> None:
        q = array(q, f"posture target (robot {self.robot.name!r}, nq = {self.model.nq})",
                  (self.model.nq,))
        self.target = q

    def _target_from(self, conf) -> None:
        self.target = conf.q.copy()

    def compute(self, conf, e, J):
        e[:] = pin.difference(self.model, self.target, conf.q)[self.selection_index]
        if J is not None:
            J[:] = self._identity
