"""Configuration: the robot's state at one tick, q plus Pinocchio data, updated once per tick."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pinocchio as pin

from . import kernel
from .errors import WbikError, array, number, shorten
from .robot import Robot

LOCAL = pin.ReferenceFrame.LOCAL
WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_PASSES = itertools.count(1)  # numbers every kinematics pass of every Configuration
_FLOAT = np.dtype(float)


class Configuration:
    """q and the kinematics computed from it.

    ``update()`` runs forward kinematics, all joint Jacobians and frame placements once; every
    accessor then only reads (the CoM and its Jacobian are computed on first request per tick).
    """

    def __init__(self, robot: Robot, q: np.ndarray | None = None,
                 frames: list[int] | None = None):
        """``frames``: when given, only these frame placements are kept up to date (enough
        for solvers that know which frames their tasks read; saves time on big models)."""
        if not isinstance(robot, Robot):
            raise WbikError(f"a Configuration needs a wbik.Robot (wbik.load_robot), got "
                            f"{shorten(robot)}")
        self.robot = robot
        self.model = robot.model
        self._nv = (robot.model.nv,)  # the shape of a step
        self.data = robot.model.createData()
        self.oMf = self.data.oMf  # the frame placements (a view kept: each lookup costs)
        self._frames = None if frames is None else sorted(set(frames))
        self._limited = robot.limited_q_index if len(robot.limited_q) else None
        # the compiled kernel's integration and kinematics pass (wbik.kernel), if active
        self._integrate = kernel.integrator(
            self, np.arange(self.model.nq)[robot.limited_q_index].tolist(), self._frames or [])
        # a number unique to each kinematics pass (of any Configuration): caches of
        # q-dependent results key on it
        self.stamp = 0
        self.q = robot.q0 if q is None else self._checked(q)
        self.update()

    def _checked(self, q) -> np.ndarray:
        try:
            q = np.array(q, dtype=float).reshape(-1)
        except (TypeError, ValueError, OverflowError):
            raise WbikError(f"q must be {self.model.nq} numbers, got {shorten(q)}") from None
        if q.shape != (self.model.nq,):
            raise WbikError(f"q has {q.size} values, robot {self.robot.name!r} has nq = "
                            f"{self.model.nq}")
        # q.dot(q) is finite for every finite q but ones beyond 1e154 (a few ns; isfinite's
        # array test, in the few-us range, only then)
        if not math.isfinite(q.dot(q)) and not np.isfinite(q).all():
            raise WbikError("q contains NaN or infinite values")
        return q

    def update(self, q: np.ndarray | None = None) -> None:
        """Set q (if given) and recompute the kinematics: the one pass per tick."""
        if q is not None:
            self.q = self._checked(q)
        self.update_kinematics()

    def update_kinematics(self) -> None:
        """The kinematics pass at the current q, which the caller vouches for (no checks)."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, self.q)  # includes forward kinematics
        if self._frames is None:
            pin.updateFramePlacements(model, data)
        else:
            update = pin.updateFramePlacement
            for frame in self._frames:
                update(model, data, frame)
        self.kinematics_updated()

    def kinematics_updated(self) -> None:
        """Say that data holds a new kinematics pass (done here, or by the compiled kernel):
        the CoM is recomputed on request and q-dependent caches see a new ``stamp``."""
        self._com_ready = False
        self.stamp = next(_PASSES)

    def integrated_to(self, q: np.ndarray) -> None:
        """Take q from this configuration's compiled integration (which did the kinematics
        pass into data already; see integrate)."""
        self.q = q
        self.kinematics_updated()

    def frame_pose(self, frame_id: int) -> pin.SE3:
        """Placement of the frame in the world, T_world_frame (a reference into data)."""
        return self.oMf[frame_id]

    def frame_jacobian(self, frame_id: int, reference=LOCAL) -> np.ndarray:
        """6 x nv Jacobian [linear; angular] of the frame, by default in the frame's own axes.

        ``LOCAL_WORLD_ALIGNED`` gives the velocity of the frame origin in world axes.
        """
        return pin.getFrameJacobian(self.model, self.data, frame_id, reference)

    def _update_com(self) -> None:
        pin.jacobianCenterOfMass(self.model, self.data, False)
        self._com_ready = True

    def com(self) -> np.ndarray:
        """Centre of mass in the world frame (m)."""
        if not self._com_ready:
            self._update_com()
        return self.data.com[0]

    def com_jacobian(self) -> np.ndarray:
        """3 x nv Jacobian of the CoM in the world frame."""
        if not self._com_ready:
            self._update_com()
        return self.data.Jcom

    def integrate(self, v: np.ndarray, dt: float = 1.0) -> np.ndarray:
        """q <- q (+) v dt on the configuration manifold (quaternions stay unit), then update.

        A limited joint never ends further outside its range than it was: this removes the
        last rounding ulp of a step that stops exactly on a limit. A step that is not nv
        finite numbers, or one that would carry q to infinity, is a WbikError (q unchanged).
        """
        if self._integrate is not None and type(dt) is float and dt == 1.0 and \
                isinstance(v, np.ndarray) and v.dtype is _FLOAT and v.shape == self._nv:
            q_new = self._integrate(self.q, v)
            if q_new is not None:  # (else: not finite, the checks below say why)
                self.integrated_to(q_new)
                return self.q
        if type(dt) is not float or dt != 1.0:
            dt = number(dt, "integrate's dt")
        if not (isinstance(v, np.ndarray) and v.dtype is _FLOAT and v.shape == self._nv):
            v = array(v, "the step v", (self.model.nv,))
        if dt != 1.0:
            with np.errstate(over="ignore"):  # (an overflow is refused just below)
                v = v * dt
        q_new = pin.integrate(self.model, self.q, v)
        if not math.isfinite(q_new.dot(q_new)):  # (NaN, inf or past 1e154: a dot is cheapest)
            if not np.all(np.isfinite(v)):
                raise WbikError(f"the step v must be finite, got {shorten(v)}")
            raise WbikError(f"the step v would carry q to infinity: {shorten(v)}")
        if self._limited is not None:
            old, new = self.q[self._limited], q_new[self._limited]
            new = np.maximum(new, np.minimum(self.robot.lower, old), out=new)
            q_new[self._limited] = np.minimum(new, np.maximum(self.robot.upper, old), out=new)
        self.q = q_new
        self.update()
        return self.q
