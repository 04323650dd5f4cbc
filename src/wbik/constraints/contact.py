"""Contacts: a frame held where it touches the world, as hard equality rows on the step.

A surface contact (a flat foot, a hand flat on a table) holds the frame's whole pose T*:

    e = log6(T*^-1 T_F)   (F's axes),   rows  J dq = -e,  J = Jlog6(T*^-1 T_F) J_F^local

A point contact (a quadruped's foot) holds the frame's origin p*, its orientation free:

    e = p_F - p*          (world axes), rows  J dq = -e,  J = J_F^world-aligned, linear part

The rows ask the step to remove the whole residual. What the linearisation leaves over one
tick (the drift, second order in the step: up to ~1e-6 m on a humanoid's squat) is known at
the next tick, as the residual less what the rows predicted, and a smooth motion drifts
nearly the same way tick after tick: so the rows also ask the step to cancel the last
drift, ``J dq = -e - drift``, which leaves only its change (third order, ~1e-9 m). After a
tick that did not hold the rows (relaxed, shortened), the estimate is wrong once and right
again at the next; one larger than ``DRIFT_CAP`` is not drift and is dropped. They are relaxable: a
contact set that cannot all hold (a foot placed out of reach) is relaxed in elastic mode,
far above every task, and reported, rather than fail the tick.

Phases say when a contact holds: ``[(start, end, pose), ...]`` in seconds (end None: to the
end of the run). A phase without a pose holds the frame where it is when the phase starts,
so a contact switching on never jerks the robot. ``update(t)`` (the loop calls it with the
time at the end of each tick) switches phases: a phase covers the ticks that end in
``(start, end]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import scipy.linalg.lapack

from .. import kernel
from ..configuration import LOCAL, WORLD_ALIGNED, Configuration
from ..errors import WbikError
from ..robot import Robot
from ..tasks.frame import as_pose

CONTACT_TYPES = ("surface", "point")
DRIFT_CAP = 1e-4  # m or rad: a larger "drift" is a tick that did not hold the rows
# m or rad: below this residual Jlog6 is the identity to 5e-8 relative, which moves the step
# by less than 1e-10 m
JLOG_IDENTITY = 1e-7
PROJECTION_TOLERANCE = 2e-7  # m or rad a contact may end a step off before it is projected


@dataclass(frozen=True)
class Phase:
    """A time span (s) during which a contact holds, and where: ``position`` (world, m) and
    ``rotation`` (world, 3x3) each default to the frame's own when the phase starts (a point
    contact holds a position only)."""

    start: float = 0.0
    end: float | None = None
    position: np.ndarray | None = None
    rotation: np.ndarray | None = None

    def covers(self, t: float) -> bool:
        """Whether a tick ending at t lies in the phase (t = 0: whether it holds at the
        start)."""
        if t == 0.0:
            return self.start <= 0.0 and (self.end is None or self.end > 0.0)
        return self.start < t and (self.end is None or t <= self.end)


def _phases(phases, name: str) -> list[Phase]:
    """Phases from Phase objects or (start, end[, pose]) tuples (pose: an SE3, a 4x4 matrix,
    (position, quat_wxyz), or a position), checked: in time order, not overlapping."""
    if phases is None:
        return [Phase()]
    out = []
    for k, p in enumerate(phases):
        if not isinstance(p, Phase):
            start, end, pose = (tuple(p) + (None, None))[:3]
            position = rotation = None
            if pose is not None:
                if np.shape(pose) == (3,):
                    position = np.array(pose, dtype=float)
                else:
                    pose = as_pose(pose)
                    position, rotation = pose.translation.copy(), pose.rotation.copy()
            p = Phase(float(start), None if end is None else float(end), position, rotation)
        if not (np.isfinite(p.start) and p.start >= 0):
            raise WbikError(f"contact {name!r} phase {k}: start must be a finite time >= 0 s, "
                            f"got {p.start}")
        if p.end is not None and not (np.isfinite(p.end) and p.end > p.start):
            raise WbikError(f"contact {name!r} phase {k}: end must be a finite time after its "
                            f"start {p.start} s (or none: to the end of the run), got {p.end}")
        if p.position is not None and not np.all(np.isfinite(p.position)):
            raise WbikError(f"contact {name!r} phase {k}: the position must be finite")
        if out and (out[-1].end is None or p.start < out[-1].end):
            raise WbikError(f"contact {name!r} phase {k} starts at {p.start} s, before the "
                            f"previous phase ends; phases are in time order and do not overlap")
        out.append(p)
    return out


class Contact:
    """One contact of ``robot``'s frame with the world (a constraint of kind "equality")."""

    kind = "equality"
    relaxable = True

    def __init__(self, robot: Robot, frame: str, type: str = "surface", phases=None,
                 points=None, name: str | None = None):
        """frame: a frame name or registry role. type: "surface" (6 rows) or "point" (3).
        phases: [Phase or (start, end[, pose])] (default: one phase over the whole run,
        held where the frame starts). points: the support points in the frame's axes (m),
        for the support polygon; default: the registry entry's ``contact_points`` for the
        frame, else a point contact's origin, else a surface contact's ``footprint``."""
        if type not in CONTACT_TYPES:
            raise WbikError(f"contact type must be 'surface' or 'point', got {type!r}")
        self.robot, self.frame, self.type = robot, frame, type
        self.frame_id = robot.frame_id(frame)
        self.name = name or frame
        self.dim = 6 if type == "surface" else 3
        self.phases = _phases(phases, self.name)
        if points is None:  # the registry's, by frame name
            points = robot.contact_points.get(robot.model.frames[self.frame_id].name)
        if points is not None:
            self.points = _points(points, self.name)
        elif type == "point":
            self.points = np.zeros((1, 3))
        else:
            self.points = footprint(robot, self.frame_id)
        axes = ["x", "y", "z", "rx", "ry", "rz"][: self.dim]
        self._labels = [f"contact/{self.name}/{a}" for a in axes]
        self.labels: list[str] = []
        self._E, self._f = np.zeros((self.dim, robot.nv)), np.zeros(self.dim)
        self._none = np.zeros((0, robot.nv)), np.zeros(0)
        self.pose: pin.SE3 | None = None  # the pose held in the current phase
        self.version = 0  # counts the switches and poses held: caches of the support key on it
        self._phase: int | None = None  # index of the current phase (None: not holding)
        self._held: int | None = None  # the phase whose pose is held
        self._predicted = np.zeros(self.dim)  # the residual the last rows predicted, ...
        self._has_predicted = False  # ... once they did
        self._compiled = kernel.active()  # the residual from the compiled kernel
        self.update(0.0)

    @property
    def active(self) -> bool:
        return self._phase is not None

    def update(self, t: float) -> None:
        """Switch to the phase covering a tick that ends at t (none: the contact is off)."""
        if self._phase is not None and self.phases[self._phase].covers(t):
            return  # (most ticks: the same phase)
        phase = next((k for k, p in enumerate(self.phases) if p.covers(t)), None)
        if phase != self._phase:
            self._phase, self.version = phase, self.version + 1

    def hold(self, conf: Configuration) -> None:
        """Hold the current phase's pose (or the frame's pose at conf, if it gives none)."""
        if self._phase is None:
            return
        phase = self.phases[self._phase]
        self.pose = conf.frame_pose(self.frame_id).copy()
        if phase.position is not None:
            self.pose.translation = phase.position
        if phase.rotation is not None and self.type == "surface":
            self.pose.rotation = phase.rotation
        self._held, self.version = self._phase, self.version + 1
        self._has_predicted = False  # no rows predicted this tick's residual yet

    def sync(self, conf: Configuration) -> None:
        """Hold the pose of a phase that started since the last call (at conf)."""
        if self._phase is not None and self._held != self._phase:
            self.hold(conf)

    def release(self) -> None:
        """Forget the held pose: the next rows hold the frame where it then is (or the
        phase's pose). For converged IK, which holds each contact at each solve's start."""
        self._held = None

    def rows(self, conf: Configuration, dt: float):
        """(E, f) for this tick: the contact's rows if it holds, else none."""
        if self._phase is None:
            self.labels = []
            return self._none
        self.sync(conf)
        E, f = self._E, self._f
        self.labels = self._labels
        if self._compiled:  # the same in one call
            kernel.compiled.contact_rows(conf, self.frame_id, self.pose, self.type == "surface",
                                         JLOG_IDENTITY, self._predicted, self._has_predicted,
                                         DRIFT_CAP, E, f)
        else:
            e = self.residual(conf, E)
            np.negative(e, out=f)
            if self._has_predicted:
                drift = e - self._predicted
                if np.abs(drift).max() < DRIFT_CAP:
                    f -= drift
            np.add(e, f, out=self._predicted)
        self._has_predicted = True
        return E, f

    def residual(self, conf: Configuration, J: np.ndarray) -> np.ndarray:
        """The residual e to the held pose (see the module), its Jacobian written into J."""
        if self._compiled:
            return kernel.compiled.contact_residual(conf, self.frame_id, self.pose,
                                                    self.type == "surface", JLOG_IDENTITY, J)
        if self.type == "surface":
            error = self.pose.actInv(conf.oMf[self.frame_id])
            e = pin.log6(error).vector
            J_local = pin.getFrameJacobian(conf.model, conf.data, self.frame_id, LOCAL)
            if np.abs(e).max() < JLOG_IDENTITY:
                J[:] = J_local  # Jlog6 = I + O(|e|): the difference is below round-off here
            else:
                np.dot(pin.Jlog6(error), J_local, out=J)
            return e
        J[:] = pin.getFrameJacobian(conf.model, conf.data, self.frame_id, WORLD_ALIGNED)[:3]
        return conf.oMf[self.frame_id].translation - self.pose.translation

    def corrected(self, residual: np.ndarray) -> None:
        """The step's end was projected back onto the pose from ``residual`` (``StepEndCheck``):
        the next rows estimate the drift as if the step had been taken alone."""
        if self._has_predicted:
            self._predicted -= residual

    def errors(self, conf: Configuration) -> dict[str, float]:
        """How far the frame is from the held pose: position (m) and, for a surface contact,
        the angle (rad). Zero while no pose is held."""
        if self.pose is None or self._phase is None:
            return {"position_error": 0.0, "orientation_error": 0.0}
        error = self.pose.actInv(conf.frame_pose(self.frame_id))
        out = {"position_error": float(np.linalg.norm(error.translation))}
        out["orientation_error"] = (float(np.linalg.norm(pin.log3(error.rotation)))
                                    if self.type == "surface" else 0.0)
        return out

    def support_points(self) -> np.ndarray:
        """The support points (k x 3, world) at the held pose; none while off."""
        if self._phase is None or self.pose is None:
            return np.zeros((0, 3))
        return _transform(self.pose, self.points)

    def __repr__(self) -> str:
        return f"Contact({self.name!r}, {self.type}, frame={self.frame!r})"


def _transform(pose: pin.SE3, points: np.ndarray) -> np.ndarray:
    """Points (k x 3) in a frame's axes, expressed where ``pose`` places the frame."""
    return points @ pose.rotation.T + pose.translation


def _points(points, name: str) -> np.ndarray:
    P = np.array(points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or not len(P) or not np.all(np.isfinite(P)):
        raise WbikError(f"contact {name!r} points must be a list of [x, y, z] (m, in the "
                        f"frame's axes), got {np.asarray(points).tolist()}")
    return P


def footprint(robot: Robot, frame_id: int) -> np.ndarray:
    """A surface contact's support points, in the frame's axes: the four corners of the
    bottom face (lowest along the frame's z) of the bounding box of the collision geometry
    that moves with the frame (a sole's box). Meshes count by their vertices, primitives by
    their bounding boxes."""
    model, geometry = robot.model, robot.collision_model
    frame = model.frames[frame_id]
    corners = []
    for g in [] if geometry is None else geometry.geometryObjects:
        if g.parentJoint != frame.parentJoint:
            continue
        # geometry placement relative to the frame: (joint -> frame)^-1 (joint -> geometry)
        placement = frame.placement.actInv(g.placement)
        corners.append(_transform(placement, _local_points(g.geometry)))
    if not corners:
        raise WbikError(f"frame {frame.name!r} of robot {robot.name!r} carries no collision "
                        "geometry to take a surface contact's footprint from: give its "
                        "support points (`points`, in the frame's axes)")
    P = np.vstack(corners)
    lo, hi = P.min(axis=0), P.max(axis=0)
    return np.array([[x, y, lo[2]] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])])


def _local_points(shape) -> np.ndarray:
    """Points of a Coal shape whose bounding box is the shape's (in the shape's frame)."""
    for attr in ("vertices", "points"):  # meshes (BVH) and convex hulls
        get = getattr(shape, attr, None)
        if get is not None:
            try:
                return np.asarray(get(), dtype=float).reshape(-1, 3)
            except (TypeError, RuntimeError, ValueError):
                pass
    shape.computeLocalAABB()
    box = shape.aabb_local
    lo, hi = np.asarray(box.min_), np.asarray(box.max_)
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                     for z in (lo[2], hi[2])])


class StepEndCheck:
    """Contacts checked at the end of each step, and projected back onto their poses when
    the step's second-order error left them off by more than ``PROJECTION_TOLERANCE``.

    The rows hold a contact to first order in the step, and their drift term takes back the
    second-order error of a smooth motion; a step that jumps (a joint meets its limit and
    the rest of the body makes up for it, seen: leg steps from 3 to 20 mrad in one tick)
    can still leave a foot ~5e-5 m off. Then one Gauss-Newton step on the contacts alone,
    the least-norm correction at the step's end, brings them back to ~1e-9 before the step
    is returned. Checking costs one forward-kinematics pass per tick; the correction, rarely
    needed, one kinematics pass and a small solve.
    """

    def __init__(self, contacts: list[Contact]):
        self.contacts = contacts
        robot = contacts[0].robot
        self.model = robot.model
        self._trial = Configuration(robot, frames=[c.frame_id for c in contacts])
        rows = sum(c.dim for c in contacts)
        self._J, self._e = np.zeros((rows, robot.nv)), np.zeros(rows)
        self._dposv = scipy.linalg.lapack.dposv
        self.corrections = 0  # steps corrected so far
        self._compiled = kernel.active()  # the check from the compiled kernel

    def _step_end_worst(self, holding, q_end) -> float:
        """The largest |log6| (surface) or |p - p*| (point) coordinate of the holding
        contacts at q_end, from a forward kinematics pass into the scratch data."""
        model, data = self.model, self._trial.data
        pin.forwardKinematics(model, data, q_end)
        worst = 0.0
        for c in holding:
            placement = pin.updateFramePlacement(model, data, c.frame_id)
            error = c.pose.actInv(placement)
            if c.type == "surface":
                worst = max(worst, np.abs(pin.log6(error).vector).max())
            else:
                worst = max(worst, np.abs(placement.translation - c.pose.translation).max())
        return worst

    @property
    def scratch_data(self):
        """The pin.Data the check's forward kinematics pass writes into."""
        return self._trial.data

    def project(self, conf: Configuration, dq: np.ndarray, lb: np.ndarray,
                ub: np.ndarray, worst: float | None = None) -> np.ndarray:
        """dq, or the step corrected so that every holding contact ends on its pose (the
        correction is kept inside the box [lb, ub]). worst: how far the holding contacts
        end off their poses after dq, when the compiled kernel measured it already."""
        holding = [c for c in self.contacts if c.active and c.pose is not None]
        if not holding:
            return dq
        model, trial = self.model, self._trial
        if worst is not None:
            if worst <= PROJECTION_TOLERANCE:
                return dq
            q_end = pin.integrate(model, conf.q, dq)
        elif self._compiled:  # (the kernel integrates on its side)
            worst = kernel.compiled.step_end_error(model, trial.data, conf.q, dq,
                                                   [c.frame_id for c in holding],
                                                   [c.pose for c in holding],
                                                   [c.type == "surface" for c in holding])
            if worst <= PROJECTION_TOLERANCE:
                return dq
            q_end = pin.integrate(model, conf.q, dq)
        else:
            q_end = pin.integrate(model, conf.q, dq)
            if self._step_end_worst(holding, q_end) <= PROJECTION_TOLERANCE:
                return dq
        trial.q = q_end  # (finite: integrated from a checked q and a finite step)
        trial.update_kinematics()  # the Jacobians at the step's end
        m = sum(c.dim for c in holding)
        J, e, start = self._J[:m], self._e[:m], 0
        for c in holding:
            e[start:start + c.dim] = c.residual(trial, J[start:start + c.dim])
            start += c.dim
        # the least-norm correction: delta = -J^T (J J^T)^-1 e (LAPACK's Cholesky solve)
        _, y, info = self._dposv(J.dot(J.T), e)
        if info != 0:  # the contacts' rows are dependent: leave the step as it is
            return dq
        delta = -J.T.dot(y)
        start = 0
        for c in holding:  # what the step alone would have left: the drift to learn from
            c.corrected(e[start:start + c.dim])
            start += c.dim
        self.corrections += 1
        corrected = pin.difference(model, conf.q, pin.integrate(model, q_end, delta))
        return np.minimum(np.maximum(corrected, lb), ub)
