"""DampingTask: penalises the step itself, ||dq||^2 (Levenberg-Marquardt style damping)."""

from __future__ import annotations

import numpy as np

from ..errors import WbikError
from ..robot import Robot, as_index
from .base import Task, as_robot


class DampingTask(Task):
    """Residual e = 0 and J = I (nv): the cost is weight * ||dq||^2, whatever the gain.

    ``joints`` (names or globs, e.g. ``["mobile_base"]`` or ``["arm_*"]``; default every
    joint) restricts it to those joints' velocity coordinates, so it weighs their motion
    only; ``weight`` is one number or one per selected coordinate (in joint order: a mobile
    base's vx, vy, wz).
    """

    def __init__(self, robot: Robot, weight=1e-6, priority: int = 0, name: str = "damping",
                 joints: list[str] | None = None):
        self.robot = as_robot(robot)
        if joints is None:
            self.selection = np.arange(robot.nv)
        elif isinstance(joints, str) or not joints:
            raise WbikError(f"damping task {name!r} joints must be a list of joint names or "
                            f"globs, got {joints!r}")
        else:
            self.selection = robot.velocity_indices(joints, f"damping task {name!r} joints")
        self.selection_index = as_index(self.selection)
        self.dim = len(self.selection)
        super().__init__(name, weight, 1.0, priority)
        self._identity = np.eye(robot.nv)[self.selection]

    def set_target(self, *_):
        raise WbikError("a damping task has no target")

    def _target_from(self, conf) -> None:
        pass

    def compute(self, conf, e, J):
        e[:] = 0.0
        if J is not None:
            J[:] = self._identity
