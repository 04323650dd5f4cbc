"""RelativeFrameTask: the pose of frame i in frame j (hand to hand, hand to object)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..robot import Robot
from .base import Task, as_robot, as_weight
from .. import kernel
from .frame import as_pose, checked_pose


class RelativeFrameTask(Task):
    """Drive T_ji = T_j^-1 T_i to a target T*_ji.

    Residual e = log6(T*^-1 T_ji) = [linear; angular], in frame i's axes (as FrameTask, with
    frame j in place of the world). With T(q (+) dq) = T exp(J^local dq) for both frames,
    T_ji moves by the body twist J_i^local - Ad(T_ji^-1) J_j^local, so
    J = Jlog6(T*^-1 T_ji) (J_i^local - Ad(T_ij) J_j^local).
    """

    dim = 6

    def __init__(self, robot: Robot, frame: str, reference: str, position_weight=1.0,
                 orientation_weight=1.0, gain: float = 1.0, priority: int = 0,
                 name: str | None = None):
        self.robot = as_robot(robot)
        self.frame, self.frame_id = frame, robot.frame_id(frame)
        self.reference, self.reference_id = reference, robot.frame_id(reference)
        weight = np.concatenate([as_weight(position_weight, 3, "position_weight"),
                                 as_weight(orientation_weight, 3, "orientation_weight")])
        super().__init__(name or f"{frame}_in_{reference}", weight, gain, priority)
        self.target = pin.SE3.Identity()
        self._compiled = kernel.active()  # (the compiled kernel checks an SE3 target)

    def value(self, conf) -> pin.SE3:
        return conf.frame_pose(self.reference_id).actInv(conf.frame_pose(self.frame_id))

    def set_target(self, pose) -> None:
        """Pose of frame i in frame j: SE3, 4x4 matrix or (position, quat_wxyz)."""
        self.target = checked_pose(pose) if self._compiled else as_pose(pose)

    def _target_from(self, conf) -> None:
        self.target = self.value(conf)

    def compute(self, conf, e, J):
        T_ji = self.value(conf)
        error = self.target.actInv(T_ji)
        e[:] = pin.log6(error).vector
        body = conf.frame_jacobian(self.frame_id) - \
            T_ji.inverse().action @ conf.frame_jacobian(self.reference_id)
        np.matmul(pin.Jlog6(error), body, out=J)

    def errors(self, conf):
        self.check_configuration(conf)
        T = self.value(conf)
        return {
            "error": float(np.linalg.norm(pin.log6(self.target.actInv(T)).vector)),
            "position_error": float(np.linalg.norm(T.translation - self.target.translation)),
            "orientation_error": float(np.linalg.norm(
                pin.log3(self.target.rotation.T @ T.rotation))),
        }
