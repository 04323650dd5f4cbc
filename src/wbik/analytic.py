"""Closed-form IK where the geometry allows it: every solution of a 6-joint chain in microseconds.

The chain from the robot's root (a floating or mobile base stays where ``reference`` puts it)
to a frame is handed to eaik's subproblem decomposition: its joint axes ``H`` (world axes)
and the offsets ``P`` between them, taken from Pinocchio with the chain's joints at zero, and
the frame's orientation there. A 6-joint chain is solved as it is; a 7-joint arm with one
joint locked at a value (``locked``); other joints of the robot keep their reference value.
eaik's angles come in (-pi, pi]: each is shifted by whole turns into the joint's limits
(joints whose range spans more than a turn have several representatives), and
least-squares branches (targets out of reach) are dropped.

Near-decomposable chains (an axis a few micro-radians off, an offset of a micrometre that
breaks an intersection) are snapped: components below ``SNAP`` are set to zero, the
decomposition solved, and each solution polished by Gauss-Newton steps on the real model
(``AnalyticResult.polished`` says so).

eaik (BSD-3) is an optional dependency; install it without its own dependencies, which wbik
does not use: ``pip install --no-deps eaik``.
"""

from __future__ import annotations

import itertools
import math
import weakref
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from . import kernel
from .errors import WbikError
from .robot import Robot, as_index
from .tasks.frame import as_pose

SNAP = 1e-5  # axis components (unitless) and offsets (m) below this are snapped to zero
POLISH_STEPS = 8  # Gauss-Newton steps at most per polished solution
POLISH_TOLERANCE = 1e-12  # m and rad: a polished solution this close is done
TURN = 2.0 * math.pi
_AXES = {"RX": (1.0, 0.0, 0.0), "RY": (0.0, 1.0, 0.0), "RZ": (0.0, 0.0, 1.0)}


def eaik_available() -> bool:
    try:
        import eaik.pybindings.EAIK  # noqa: F401
    except ImportError:
        return False
    return True


@dataclass
class AnalyticResult:
    """Every IK branch of one target inside the joint limits, closest to the reference first:
    ``solutions`` (k x nq, one row per branch, each at its whole-turn representative nearest
    the reference; k = 0 when the target is out of reach); ``every()`` adds the other
    representatives. ``polished``: the chain was snapped and the solutions refined on the
    real model."""

    solutions: np.ndarray
    polished: bool = False
    _source: tuple | None = field(default=None, repr=False)

    @property
    def best(self) -> np.ndarray | None:
        """The solution closest to the reference, or None when the target has none."""
        return self.solutions[0] if len(self.solutions) else None

    def every(self) -> list[np.ndarray]:
        """All solutions inside the limits, every whole-turn shift included, sorted by
        distance to the reference."""
        if self._source is None:
            return list(self.solutions)
        ik, ref = self._source
        return ik._every(self.solutions, ref, ik._angles(ref))


class AnalyticIK:
    """The closed-form IK of ``frame`` on ``robot`` (see the module)."""

    def __init__(self, robot: Robot, frame: str, locked: dict[str, float] | None = None,
                 reference: np.ndarray | None = None):
        try:
            import eaik.pybindings.EAIK as eaik
        except ImportError:
            raise WbikError("closed-form IK needs eaik: pip install --no-deps eaik") from None
        model = robot.model
        self.robot, self.frame, self.frame_id = robot, frame, robot.frame_id(frame)
        self.reference = robot.q0 if reference is None else np.array(reference, dtype=float)
        base = {model.getJointId(n) for n in model.names[1:]
                if model.joints[model.getJointId(n)].shortname() in
                ("JointModelFreeFlyer", "JointModelPlanar")}
        chain = [j for j in model.supports[model.frames[self.frame_id].parentJoint]
                 if j > 0 and j not in base]
        locked = dict(locked or {})
        for name in locked:
            if robot.joint_id(name) not in chain:
                raise WbikError(f"locked joint {name!r} does not move frame {frame!r}")
        axes = []
        for j in chain:
            axis = _revolute_axis(model.joints[j])
            if axis is None:
                raise WbikError(
                    f"no closed-form IK for {frame!r}: joint {model.names[j]!r} "
                    f"({model.joints[j].shortname()}) is not revolute; the decomposition "
                    "solves revolute chains")
            axes.append(axis)
        free = [j for j in chain if model.names[j] not in locked]
        if len(free) != 6:
            hint = (" lock one of them at a value (locked={joint: value})" if len(free) == 7
                    else "")
            raise WbikError(f"no closed-form IK for {frame!r}: the chain from the base has "
                            f"{len(free)} free joints, the decomposition solves 6;{hint}")
        self.chain, self.free = chain, [chain.index(j) for j in free]
        self.q_index = [model.idx_qs[j] for j in chain]
        self.continuous = [model.nqs[j] == 2 for j in chain]
        # the chain at zero (the other joints at the reference): axes and offsets in world
        q = self.reference.copy()
        for iq, turn in zip(self.q_index, self.continuous):
            q[iq:iq + (2 if turn else 1)] = (1.0, 0.0) if turn else 0.0
        data = model.createData()
        pin.framesForwardKinematics(model, data, q)
        origins = [data.oMi[j].translation for j in chain]
        H = np.array([data.oMi[j].rotation @ a for j, a in zip(chain, axes)])
        base_origin = data.oMi[model.parents[chain[0]]].translation
        P = np.array([origins[0] - base_origin] + [b - a for a, b in zip(origins, origins[1:])]
                     + [data.oMf[self.frame_id].translation - origins[-1]])
        R = data.oMf[self.frame_id].rotation
        self._base = pin.SE3(np.eye(3), base_origin)  # eaik's origin: the chain's root joint
        fixed = [(chain.index(robot.joint_id(n)), float(v)) for n, v in locked.items()]
        snapped = [_snap(A) for A in (H, P, R)]
        # (changes below 1e-10, round-off in a URDF's angles, move the pose by less than that:
        # no polish needed)
        self.snapped = any(np.abs(A - B).max() > 1e-10 for A, B in zip((H, P, R), snapped))
        self._eaik = eaik.Robot(snapped[0].T, snapped[1].T, snapped[2], fixed, True)
        if not self._eaik.has_known_decomposition():
            raise WbikError(
                f"no closed-form IK for {frame!r} of robot {robot.name!r}: its joint axes "
                f"({self._eaik.get_kinematic_family()}) have no known subproblem "
                "decomposition (it needs, e.g., three consecutive axes that intersect or are "
                "parallel); solve_ik solves it numerically")
        self.family = self._eaik.get_kinematic_family()
        limited = dict(zip(robot.limited_q, zip(robot.lower, robot.upper)))
        self._limits = np.array([limited.get(i, (-np.inf, np.inf)) for i in self.q_index])
        self._lo, self._hi = self._limits[:, 0], self._limits[:, 1]
        self._qi = as_index(self.q_index)  # a slice when contiguous
        self._base_at_origin = not np.any(base_origin)
        self._none = np.zeros((0, model.nq))
        self._any_continuous = any(self.continuous)
        self._data = data
        # the branches' shifts and sort in the kernel (None on the Python path)
        self._compiled = None if not kernel.active() else kernel.compiled.AnalyticBranches(
            self.q_index, self.continuous, self._lo.copy(), self._hi.copy())

    def solve(self, pose, reference: np.ndarray | None = None) -> AnalyticResult:
        """Every branch reaching ``pose`` (world; SE3, 4x4 or (position, quat_wxyz)) within
        the limits, nearest ``reference`` (default: the solver's reference q) first."""
        T = pose if isinstance(pose, pin.SE3) else as_pose(pose)
        ref = self.reference if reference is None else np.asarray(reference, dtype=float)
        Q = self._raw(self.target(T))
        return AnalyticResult(self._none) if Q is None else self._branches(Q, T, ref)

    def target(self, T: pin.SE3) -> np.ndarray:
        """The pose as eaik takes it: 4x4, from the chain's root."""
        return T.homogeneous if self._base_at_origin else self._base.actInv(T).homogeneous

    def _raw(self, target: np.ndarray) -> np.ndarray | None:
        """eaik's exact solutions (angles in (-pi, pi]), None if there is none."""
        sol = self._eaik.calculate_IK(target)
        ls = sol.is_LS  # (count_nonzero: a tenth of ls.any()'s cost on these short arrays)
        least_squares = np.count_nonzero(ls)
        if least_squares == len(ls):  # (most of a 7-joint sweep's locked values)
            return None
        return sol.Q.compress(~ls, axis=0) if least_squares else sol.Q

    def _branches(self, Q: np.ndarray, T: pin.SE3, ref: np.ndarray) -> AnalyticResult:
        """The solutions Q shifted into the limits and sorted (see ``solve``)."""
        if self._compiled is not None:
            solutions = self._compiled(Q, ref)
        else:
            solutions = self._python_branches(Q, ref)
        if self.snapped and len(solutions):
            polished = [q for q in (self._polish(q, T) for q in solutions) if q is not None]
            solutions = np.array(polished) if polished else self._none
        return AnalyticResult(solutions, self.snapped, (self, ref))

    def _python_branches(self, Q: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """_branches' shifts and sort on the Python path (the kernel's AnalyticBranches)."""
        a_ref = self._angles(ref)
        # per joint the whole-turn shift nearest the reference ...
        S = a_ref - Q  # (in place: each numpy call on these small arrays costs ~0.5 us)
        S *= 1.0 / TURN
        np.rint(S, out=S)
        S *= TURN
        S += Q
        outside = (S < self._lo) | (S > self._hi)
        if outside.any():  # ... else the nearest that is inside the limits, if one is
            S = self._into_limits(S, outside)
            if not len(S):
                return self._none
        D = S - a_ref
        D *= D
        return self._qs(ref, S[D.sum(axis=1).argsort(kind="stable")])

    # ---- helpers -------------------------------------------------------------------------
    def _into_limits(self, S: np.ndarray, outside: np.ndarray) -> np.ndarray:
        """The rows of S with each angle outside its limits shifted by whole turns into them
        (toward the nearer limit first); rows where some angle has no shift inside dropped.
        Angles within 1e-12 of a limit are put on it."""
        lo, hi = self._lo, self._hi
        S = S + TURN * (np.maximum(np.ceil((lo - S) / TURN), 0.0)
                        - np.maximum(np.ceil((S - hi) / TURN), 0.0)) * outside
        S = np.where(np.abs(S - lo) < 1e-12, lo, np.where(np.abs(S - hi) < 1e-12, hi, S))
        return S[((S >= lo) & (S <= hi)).all(axis=1)]

    def _angles(self, q: np.ndarray) -> np.ndarray:
        """The chain's joint angles in q (continuous joints from their cos, sin)."""
        if not self._any_continuous:
            return q[self._qi]
        return np.array([math.atan2(q[i + 1], q[i]) if turn else q[i]
                         for i, turn in zip(self.q_index, self.continuous)])

    def _qs(self, ref: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """Full configurations (rows): ref with the chain's joints at each row of angles."""
        Q = np.empty((len(angles), len(ref)))
        Q[:] = ref
        if not self._any_continuous:
            Q[:, self._qi] = angles
            return Q
        for k, (i, turn) in enumerate(zip(self.q_index, self.continuous)):
            if turn:
                Q[:, i], Q[:, i + 1] = np.cos(angles[:, k]), np.sin(angles[:, k])
            else:
                Q[:, i] = angles[:, k]
        return Q

    def _q(self, ref: np.ndarray, angles: np.ndarray) -> np.ndarray:
        return self._qs(ref, angles[None, :])[0]

    def _every(self, branches, ref, angles_ref):
        lo, hi = self._lo, self._hi
        out = []
        for q in branches:
            a = self._angles(q)
            options = [[v for v in (a[k] + TURN * n for n in range(-3, 4)) if lo[k] <= v <= hi[k]]
                       if not self.continuous[k] else [a[k]] for k in range(len(a))]
            for combo in itertools.product(*options):
                out.append(self._q(ref, np.array(combo)))
        out.sort(key=lambda q: float(np.sum((self._angles(q) - angles_ref) ** 2)))
        return out

    def _polish(self, q: np.ndarray, T: pin.SE3) -> np.ndarray | None:
        """Gauss-Newton on the real model's frame pose over the free joints; None if it
        does not get within POLISH_TOLERANCE or leaves the limits."""
        model, data, fid = self.robot.model, self._data, self.frame_id
        cols = [model.idx_vs[self.chain[k]] for k in self.free]
        for _ in range(POLISH_STEPS):
            pin.framesForwardKinematics(model, data, q)
            error = T.actInv(data.oMf[fid])
            e = pin.log6(error).vector
            if np.abs(e).max() < POLISH_TOLERANCE:
                a = self._angles(q)
                lo, hi = self._limits[:, 0], self._limits[:, 1]
                return q if np.all((a >= lo - 1e-12) & (a <= hi + 1e-12)) else None
            J = pin.Jlog6(error) @ pin.computeFrameJacobian(model, data, q, fid,
                                                            pin.ReferenceFrame.LOCAL)[:, cols]
            v = np.zeros(model.nv)
            v[cols] = -np.linalg.solve(J, e)
            q = pin.integrate(model, q, v)
        return None


def _revolute_axis(joint) -> np.ndarray | None:
    """The joint's axis in its own frame, for revolute joints (bounded or continuous)."""
    name = joint.shortname()
    for key, axis in _AXES.items():
        if name in (f"JointModel{key}", f"JointModelRUB{key[1]}"):
            return np.array(axis)
    if name in ("JointModelRevoluteUnaligned", "JointModelRevoluteUnboundedUnaligned"):
        return np.array(joint.extract().axis, dtype=float)
    return None


def _snap(A: np.ndarray) -> np.ndarray:
    """Components below SNAP set to zero, and those within SNAP of +-1 set to +-1."""
    A = np.where(np.abs(A) < SNAP, 0.0, A)
    return np.where(np.abs(np.abs(A) - 1.0) < SNAP, np.sign(A), A)


def analytic_ik(robot: Robot, frame: str, locked: dict[str, float] | None = None,
                reference: np.ndarray | None = None) -> AnalyticIK:
    """The closed-form IK of ``frame`` (see ``AnalyticIK``); a ``WbikError`` says why when
    the chain has no known decomposition."""
    return AnalyticIK(robot, frame, locked, reference)


_SEEDERS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def seeder(robot: Robot, frame: str):
    """The closed form that seeds converged IK of ``frame``: an ``AnalyticIK`` for a 6-joint
    chain, an ``AnalyticSweep`` for a 7-joint arm, None when eaik is missing or the chain has
    no known decomposition (kept per robot and frame)."""
    per_robot = _SEEDERS.setdefault(robot, {})
    if frame not in per_robot:
        found = None
        if eaik_available():
            try:
                found = AnalyticIK(robot, frame)
            except WbikError as exc:
                if "lock one of them" in str(exc):
                    try:
                        found = AnalyticSweep(robot, frame)
                    except WbikError:
                        found = None
        per_robot[frame] = found
    return per_robot[frame]


class AnalyticSweep:
    """A 7-joint arm's closed form: the redundant joint (``joint``, by default the chain's
    last) locked at ``values`` values swept over its range (the arm's self-motion); the first
    value with a solution gives the target's branches.

    The sweep starts at the value nearest the reference's, then tries each time the value
    farthest from all those tried. A target's feasible values form a few wide intervals
    (on the panda about a third of the range), so the neighbours of a value that failed
    likely fail too: on 500 random panda targets this order needs 2 tries at the median
    (3.3 on average) where trying the nearest values first needed 3 (5.3)."""

    def __init__(self, robot: Robot, frame: str, joint: str | None = None, values: int = 16,
                 reference: np.ndarray | None = None):
        model = robot.model
        fid = robot.frame_id(frame)
        chain = [j for j in model.supports[model.frames[fid].parentJoint] if j > 0
                 and model.joints[j].shortname() not in ("JointModelFreeFlyer",
                                                        "JointModelPlanar")]
        joint = joint or model.names[chain[-1]]
        j = robot.joint_id(joint)
        iq = model.idx_qs[j]
        limited = dict(zip(robot.limited_q, zip(robot.lower, robot.upper)))
        lo, hi = limited.get(iq, (-math.pi, math.pi))
        self.joint, self.q_index = joint, iq
        self.values = np.linspace(lo, hi, values + 2)[1:-1]  # inside the range
        self._solvers = [AnalyticIK(robot, frame, {joint: v}, reference) for v in self.values]
        self.family = self._solvers[0].family
        self._spacing = (hi - lo) / (values + 1)
        self._orders = [_spread_order(self.values, k) for k in range(len(self.values))]

    def solve(self, pose, reference: np.ndarray | None = None) -> AnalyticResult:
        first = self._solvers[0]
        T = pose if isinstance(pose, pin.SE3) else as_pose(pose)
        ref = first.reference if reference is None else np.asarray(reference, dtype=float)
        target = first.target(T)  # (the same chain root for every locked value)
        # the value nearest the reference's (the values are evenly spaced)
        nearest = min(max(round((ref[self.q_index] - self.values[0]) / self._spacing), 0),
                      len(self.values) - 1)
        for k in self._orders[nearest]:
            solver = self._solvers[k]
            Q = solver._raw(target)  # most values fail here, cheaply
            if Q is not None:
                result = solver._branches(Q, T, ref)
                if len(result.solutions):
                    return result
        return AnalyticResult(first._none)


def _spread_order(values: np.ndarray, first: int) -> list[int]:
    """The indices of ``values``: ``first``, then each time the value farthest from all those
    already taken (the lowest index on ties)."""
    order = [first]
    gap = np.abs(values - values[first])
    for _ in range(len(values) - 1):
        k = int(np.argmax(gap))
        order.append(k)
        np.minimum(gap, np.abs(values - values[k]), out=gap)
    return order
