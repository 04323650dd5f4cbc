"""JointLimitTask: the seeds' soft penetration of the joint limits, with a margin m."""

from __future__ import annotations

import numpy as np

from ..errors import WbikError, number
from ..robot import Robot
from .base import Task, as_robot


class JointLimitTask(Task):
    """phi = 1/m sum_i [m - q_i + q_low,i]^+ + [m + q_i - q_hi,i]^+ over the limited joints.

    Zero while every joint keeps a margin m (rad or m) from its limits, growing linearly
    inside the margin. Residual e = phi (target 0); Jacobian row 1/m (-[inside low margin] +
    [inside high margin]) on each joint's velocity index. Non-smooth at the margin's edge.
    """

    dim = 1

    def __init__(self, robot: Robot, margin: float = 0.1, weight=1.0, gain: float = 1.0,
                 priority: int = 0, name: str = "joint_limits"):
        self.robot = as_robot(robot)
        self.margin = number(margin, "joint-limit margin", low=0.0, low_open=True)
        self.q_idx, self.v_idx = robot.limited_q, robot.limited_v
        self.lower, self.upper = robot.lower, robot.upper
        super().__init__(name, weight, gain, priority)
        self.target = 0.0

    def set_target(self, *_):
        raise WbikError("a joint-limit task has no target: it always drives its "
                        "penetration to 0")

    def _target_from(self, conf) -> None:
        pass

    def compute(self, conf, e, J):
        m, q = self.margin, conf.q[self.q_idx]
        low = m - q + self.lower
        high = m + q - self.upper
        e[0] = (np.sum(np.maximum(low, 0.0)) + np.sum(np.maximum(high, 0.0))) / m
        J[0] = 0.0
        J[0, self.v_idx] = ((high > 0).astype(float) - (low > 0)) / m
