"""PostureTask (the seeds' "homing"): the joint coordinates themselves."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import WbikError
from ..robot import Robot, as_index
from .base import Task


class PostureTask(Task):
    """Drive the joints to a posture q*.

    Residual e = q (-) q* (pin.difference, so continuous joints wrap), restricted to the
    joints that are not the floating or mobile base (``robot.base_v``): a posture says
    nothing about where the robot stands. Jacobian: the identity on those velocity
    coordinates (exact for one-dof and continuous joints).
    """

    def __init__(self, robot: Robot, weight=1.0, gain: float = 1.0, priority: int = 0,
                 name: str = "posture"):
        self.model = robot.model
        start = robot.base_v.stop  # 6 (free flyer), 3 (mobile base) or 0
        self.selection = np.arange(start, robot.nv)
        self.selection_index = as_index(self.selection)
        self.dim = len(self.selection)
        super().__init__(name, weight, gain, priority)
        self._identity = np.eye(robot.nv)[self.selection]
        self.target = robot.q0

    def set_target(self, q) -> None:
        q = np.array(q, dtype=float).reshape(-1)
        if q.shape != (self.model.nq,) or not np.all(np.isfinite(q)):
            raise WbikError(f"posture target needs {self.model.nq} finite values")
        self.target = q

    def set_target_from_configuration(self, conf) -> None:
        self.target = conf.q.copy()

    def compute(self, conf, e, J):
        e[:] = pin.difference(self.model, self.target, conf.q)[self.selection_index]
        if J is not None:
            J[:] = self._identity
