"""JointCouplingTask: a linear relation between joints, sum_i c_i q_i = b."""

from __future__ import annotations

import numpy as np

from ..errors import WbikError, number, shorten
from ..robot import Robot
from .base import Task, as_robot


class JointCouplingTask(Task):
    """Residual e = sum_i c_i q_i - b (rad or m); Jacobian c_i on joint i's velocity index.

    ``coefficients`` maps one-dof joint names to c_i, e.g. {"finger_a": 1, "finger_b": -1}
    with b = 0 keeps two fingers equal (a mimic joint).
    """

    dim = 1

    def __init__(self, robot: Robot, coefficients: dict[str, float], offset: float = 0.0,
                 weight=1.0, gain: float = 1.0, priority: int = 0, name: str = "coupling"):
        self.robot = as_robot(robot)
        if not isinstance(coefficients, dict) or not coefficients:
            raise WbikError("a joint coupling needs at least one joint coefficient (a mapping "
                            f"of joint names to numbers), got {shorten(coefficients)}")
        m = robot.model
        self.q_idx, self.v_idx, c = [], [], []
        for joint, coefficient in coefficients.items():
            j = robot.joint_id(joint)
            if m.nqs[j] != 1 or m.nvs[j] != 1:
                raise WbikError(f"joint {joint!r} is not a one-dof joint; it cannot be coupled")
            self.q_idx.append(m.idx_qs[j])
            self.v_idx.append(m.idx_vs[j])
            c.append(number(coefficient, f"joint coupling coefficient of {joint!r}"))
        self.coefficients = np.array(c)
        offset = number(offset, "joint coupling offset")
        self.row = np.zeros(robot.nv)
        np.add.at(self.row, self.v_idx, self.coefficients)
        super().__init__(name, weight, gain, priority)
        self.target = float(offset)

    def set_target(self, offset: float) -> None:
        self.target = number(offset, "joint coupling offset")

    def _target_from(self, conf) -> None:
        pass  # the relation is the target

    def compute(self, conf, e, J):
        e[0] = self.coefficients @ conf.q[self.q_idx] - self.target
        J[0] = self.row
