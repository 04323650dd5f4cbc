"""FrameTask: the full pose of a frame, as an SE(3) log error."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .. import kernel
from ..configuration import LOCAL, Configuration
from ..errors import FLOAT, LARGEST, WbikError, array, shorten
from ..robot import Robot
from .base import Task, as_robot, as_vector3, as_weight


# How far from a rotation (|R^T R - I|, |det R - 1|) and from [0 0 0 1] a given matrix may
# be: round-off of a rotation computed elsewhere, not a scaled or sheared frame.
RIGID_TOLERANCE = 1e-6


def as_pose(pose) -> pin.SE3:
    """An SE3, a 4x4 homogeneous matrix (a rigid transform), or (position, quat_wxyz) as a
    pin.SE3; anything else (a 3x3 matrix, a scaled or sheared 4x4, NaN) is a WbikError."""
    if isinstance(pose, pin.SE3):
        # (the per-tick path of a moving target: a few cheap products; the slow path says
        # what is wrong)
        R, t = pose.rotation, pose.translation
        x, y, z = t.tolist()  # (plain floats: no overflow warning on a huge one)
        if _rigid(R.tolist()) and x * x + y * y + z * z <= LARGEST**2:
            return pose.copy()
        return pin.SE3(as_matrix(R), as_position(t))
    if isinstance(pose, tuple) and len(pose) == 2:
        return pin.SE3(as_rotation(pose[1]), as_position(pose[0]))
    if isinstance(pose, (list, tuple, np.ndarray)):
        m = array(pose, "a pose (an SE3, a 4x4 matrix or (position, quat_wxyz))")
        if m.shape == (4, 4):
            if np.max(np.abs(m[3] - (0.0, 0.0, 0.0, 1.0))) > RIGID_TOLERANCE:
                raise WbikError(f"a 4x4 pose's last row must be [0, 0, 0, 1], got "
                                f"{shorten(m[3])}")
            return pin.SE3(as_matrix(m[:3, :3]), m[:3, 3].copy())
    raise WbikError("a pose is an SE3, a 4x4 homogeneous matrix or (position, quat_wxyz), "
                    f"got {shorten(pose)}")


def checked_pose(pose) -> pin.SE3:
    """``as_pose`` with the compiled kernel's check of an SE3 first (the per-tick path of a
    moving target, in a third of the time); as_pose says what is wrong with the rest."""
    if kernel.compiled is None:  # (a task unpickled where no kernel was built)
        return as_pose(pose)
    out = kernel.compiled.checked_pose(pose, RIGID_TOLERANCE, LARGEST)
    return as_pose(pose) if out is None else out


def _rigid(rows) -> bool:
    """Whether a 3x3 matrix (as nested lists) is a rotation to RIGID_TOLERANCE: orthonormal
    rows, determinant +1 (plain floats: a tenth of the cost of numpy on 9 numbers). False for
    NaN."""
    (a, b, c), (d, f, g), (h, i, j) = rows
    tol = RIGID_TOLERANCE
    det = a * (f * j - g * i) - b * (d * j - g * h) + c * (d * i - f * h)
    return (abs(a * a + b * b + c * c - 1.0) <= tol and abs(d * d + f * f + g * g - 1.0) <= tol
            and abs(h * h + i * i + j * j - 1.0) <= tol and abs(a * d + b * f + c * g) <= tol
            and abs(a * h + b * i + c * j) <= tol and abs(d * h + f * i + g * j) <= tol
            and abs(det - 1.0) <= tol)


def as_position(value) -> np.ndarray:
    """3 finite numbers (m) of magnitude at most wbik.errors.LARGEST."""
    return array(value, "a position (m)", (3,))


def as_matrix(R) -> np.ndarray:
    """A 3x3 rotation matrix (orthonormal, det +1, to RIGID_TOLERANCE), made exactly one."""
    R = array(R, "a rotation matrix", (3, 3))
    if not _rigid(R.tolist()):
        raise WbikError(f"a rotation matrix must be orthonormal with determinant +1 (a rigid "
                        f"frame, not scaled, sheared or mirrored), got {shorten(R)}")
    q = pin.Quaternion(R)
    q.normalize()
    return q.toRotationMatrix()


def as_rotation(quat_wxyz) -> np.ndarray:
    """Rotation matrix of a quaternion given in (w, x, y, z) order; it is normalised."""
    q = array(quat_wxyz, "a quaternion (w, x, y, z)").reshape(-1)
    n = np.linalg.norm(q) if q.size == 4 else 0.0
    if q.size != 4 or not np.isfinite(n) or n < 1e-9:
        raise WbikError(f"a quaternion needs 4 finite numbers (w, x, y, z), not all zero; "
                        f"got {shorten(quat_wxyz)}")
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
        self.robot = as_robot(robot)
        self.frame = frame
        self.frame_id = robot.frame_id(frame)
        weight = np.concatenate([as_weight(position_weight, 3, "position_weight"),
                                 as_weight(orientation_weight, 3, "orientation_weight")])
        super().__init__(name or frame, weight, gain, priority)
        self.target = pin.SE3.Identity()
        self._compiled = kernel.active()  # (the compiled kernel checks an SE3 target)

    def set_target(self, pose) -> None:
        """Target pose in the world frame: SE3, 4x4 matrix or (position, quat_wxyz)."""
        self.target = checked_pose(pose) if self._compiled else as_pose(pose)

    def set_target_position(self, position) -> None:
        """Move the target's origin to ``position`` (3 numbers, m, world frame), its
        orientation kept."""
        if (self._compiled and type(position) is np.ndarray and position.dtype is FLOAT
                and kernel.compiled is not None):
            # (a moving target's per-tick path: the kernel's check and copy, a sixth of the time)
            moved = kernel.compiled.moved_pose(self.target, position, LARGEST)
            if moved is not None:
                self.target = moved
                return
        target = self.target.copy()
        target.translation = as_vector3(position, "target position")
        self.target = target

    def _target_from(self, conf: Configuration) -> None:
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
        self.check_configuration(conf)
        if self._compiled and kernel.compiled is not None:  # (the same three norms)
            error, position, orientation = kernel.compiled.frame_errors(
                conf.data, self.frame_id, self.target)
            return {"error": error, "position_error": position,
                    "orientation_error": orientation}
        error = self.target.actInv(conf.frame_pose(self.frame_id))
        v, p = pin.log6(error).vector, error.translation
        w = v[3:]
        return {"error": math.sqrt(v.dot(v)), "position_error": math.sqrt(p.dot(p)),
                "orientation_error": math.sqrt(w.dot(w))}
