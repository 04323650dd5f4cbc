"""FrameTask: the full pose of a frame, as an SE(3) log error."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ..configuration import LOCAL, Configuration
from ..errors import WbikError
from ..robot import Robot
from .base import Task, as_weight


def as_pose(pose) -> pin.SE3:
    """An SE3, a 4x4 homogeneous matrix, or (position, quat_wxyz) as a pin.SE3."""
    if isinstance(pose, pin.SE3):
        return pose.copy()
    if isinstance(pose, tuple) and len(pose) == 2:
        position, quat_wxyz = (np.asarray(x, dtype=float) for x in pose)
        return pin.SE3(as_rotation(quat_wxyz), position)
    m = np.asarray(pose, dtype=float)
    if m.shape != (4, 4) or not np.all(np.isfinite(m)):
        raise WbikError("a pose is an SE3, a finite 4x4 matrix or (position, quat_wxyz)")
    return pin.SE3(m)


def as_rotation(quat_wxyz) -> np.ndarray:
    """Rotation matrix of a quaternion given in (w, x, y, z) order; it is normalised."""
    q = np.asarray(quat_wxyz, dtype=float).reshape(-1)
    n = np.linalg.norm(q) if q.size == 4 else 0.0
    if q.size != 4 or not np.isfinite(n) or n < 1e-9:
        raise WbikError(f"a quaternion needs 4 finite numbers (w, x, y, z), not all zero; "
                        f"got {q.tolist()}")
    w, x, y, z = q / n
    return pin.Quaternion(w, x, y, z).toRotationMatrix()


class FrameTask(Task):
    """Drive frame F to a target pose T*.

    Residual e = log6(T*^-1 T_F) = [linear; angular]: the twist that carries the target onto
    the frame, in the target's (equally the frame's) axes; zero at the target. Jacobian
    J = Jlog6(T*^-1 T_F) J_F^local, with J_F^local the frame Jacobian in F's own axes.
    Weights: ``position_weight`` on the three linear rows, ``orientation_weight`` on the three
    angular rows (each a number or 3 numbers).
    """

    dim = 6

    def __init__(self, robot: Robot, frame: str, position_weight=1.0, orientation_weight=1.0,
                 gain: float = 1.0, priority: int = 0, name: str | None = None):
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        weight = np.concatenate([as_weight(position_weight, 3, "position_weight"),
                                 as_weight(orientation_weight, 3, "orientation_weight")])
        super().__init__(name or frame, weight, gain, priority)
        self.target = pin.SE3.Identity()

    def set_target(self, pose) -> None:
        """Target pose in the world frame: SE3, 4x4 matrix or (position, quat_wxyz)."""
        self.target = as_pose(pose)

    def set_target_from_configuration(self, conf: Configuration) -> None:
        self.target = conf.frame_pose(self.frame_id).copy()

    def compute(self, conf, e, J):
        frame = self.frame_id
        error = self.target.actInv(conf.oMf[frame])
        e[:] = pin.log6(error).vector
        # np.dot, not np.matmul: for these small matrices its call costs half as much
        np.dot(pin.Jlog6(error), pin.getFrameJacobian(conf.model, conf.data, frame, LOCAL),
               out=J)

    def errors(self, conf):
        """|log6|, |p - p*| (m) and the angle of R*^T R (rad), all from T*^-1 T: its
        translation is R*^T (p - p*), of the same norm, and log6's angular part is log3 of
        its rotation."""
        error = self.target.actInv(conf.frame_pose(self.frame_id))
        v, p = pin.log6(error).vector, error.translation
        w = v[3:]
        return {"error": math.sqrt(v.dot(v)), "position_error": math.sqrt(p.dot(p)),
                "orientation_error": math.sqrt(w.dot(w))}
