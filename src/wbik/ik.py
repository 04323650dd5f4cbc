"""Converged inverse kinematics: find q that achieves a set of targets to a tolerance.

The seeds' Gauss-Newton iteration on the sum of the targets' squared residuals, damped as
Levenberg-Marquardt (the seeds' damped pseudo-inverse, its damping adapted to the steps and
to the residual), each step a small QP so the joint limits hold exactly.
Random restarts inside the limits, within a time budget, escape local minima and limits.
With a collision scene, each step also keeps every pair within the influence distance from
closing more than a fraction of its gap to the safety distance (linearised rows of the same
QP), and a solution closer than the safety distance is not converged. With contacts
(``wbik.Contact``: a foot held where it stands at the start), each step meets their rows
``J dq = -e`` as equalities, and a solution is converged only with every contact within the
position and orientation tolerances of its pose.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import scipy.linalg.lapack

from . import kernel
from .configuration import Configuration
from .errors import WbikError
from .qp import INF
from .robot import Robot, as_index
from .tasks import FrameTask, OrientationTask, PositionTask, RelativeFrameTask, Task
from .tasks.base import check_unique_names
from .tasks.frame import as_pose


@dataclass
class IKResult:
    """q (best found) and how it was found. ``residuals`` per task: its ``errors()``."""

    q: np.ndarray
    converged: bool
    residuals: dict[str, dict[str, float]] = field(default_factory=dict)
    iterations: int = 0
    restarts: int = 0
    time: float = 0.0  # s
    # smallest pair distance at q with a collision scene (m; None without one, or when no
    # pair is within the influence distance)
    min_distance: float | None = None
    # which path converged: "analytic" (a closed-form solution, as it is), "numerical from
    # an analytic seed", "numerical" (from q_init or a random restart); "" if none did
    path: str = ""

    @property
    def status(self) -> str:
        return "converged" if self.converged else "not converged"

    def joint_values(self, robot: Robot) -> dict[str, list[float]]:
        m = robot.model
        return {m.names[j]: self.q[m.idx_qs[j]:m.idx_qs[j] + m.nqs[j]].tolist()
                for j in range(1, m.njoints)}


def make_targets(robot: Robot, targets) -> list[Task]:
    """Tasks from a Task, a list of them, or {frame: pose | position} (world frame)."""
    if isinstance(targets, Task):
        return [targets]
    if isinstance(targets, dict):
        if not targets:
            raise WbikError("IK targets are empty: give at least one {frame: pose or position}")
        tasks = []
        for frame, goal in targets.items():
            if isinstance(goal, (pin.SE3, tuple)) or np.shape(goal) == (4, 4):
                task = FrameTask(robot, frame)
                task.set_target(as_pose(goal))
            else:
                task = PositionTask(robot, frame)
                task.set_target(goal)
            tasks.append(task)
        return tasks
    tasks = list(targets)
    if not tasks or not all(isinstance(t, Task) for t in tasks):
        raise WbikError("IK targets are a Task, a list of Tasks or {frame: pose or position}")
    return tasks


def _tolerances(tasks, position_tolerance, orientation_tolerance, tolerance):
    """(task name, key of its errors(), tolerance) triples: converged when every one holds.

    Poses are judged on their true position and orientation errors, not on the log6
    residual, whose linear part is not the position error away from the goal."""
    out = []
    for t in tasks:
        if isinstance(t, (FrameTask, RelativeFrameTask)):
            out += [(t.name, "position_error", position_tolerance),
                    (t.name, "orientation_error", orientation_tolerance)]
        elif isinstance(t, PositionTask):
            out.append((t.name, "error", position_tolerance))
        elif isinstance(t, OrientationTask):
            out.append((t.name, "error", orientation_tolerance))
        else:
            out.append((t.name, "error", tolerance))
    return out


class _Residual:
    """The stacked residual of the targets, weighted, and its Jacobian at one q (a buffer);
    with a collision scene, also the distances of the pairs in range there; with contacts,
    their residuals and Jacobians (counted in the cost with weight 1: the steps' equality
    rows keep them near zero)."""

    def __init__(self, tasks, nv, sqrt_w, scene=None, contacts=(), model=None, frames=()):
        self.scene, self.distances = scene, None
        mc = sum(c.dim for c in contacts)
        self.ce, self.CE = np.zeros(mc), np.zeros((mc, nv))
        self.contact_views, start = [], 0
        for c in contacts:
            self.contact_views.append((c, self.ce[start:start + c.dim],
                                       self.CE[start:start + c.dim]))
            start += c.dim
        m = sum(t.dim for t in tasks)
        self.e, self.J, self.b = np.zeros(m), np.zeros((m, nv)), np.zeros(m)
        self.views, start = [], 0
        for t in tasks:
            self.views.append((t, self.e[start:start + t.dim], self.J[start:start + t.dim]))
            start += t.dim
        # the compiled kernel (wbik.kernel), when active: the kinematics pass and the rows of
        # the tasks it knows in one call; the others computed here after it
        self.rows, self.python_views = (None, self.views) if model is None else \
            kernel.task_rows(model, self.J, self.e, self.views, frames)
        self.sqrt_w = sqrt_w
        if np.all(sqrt_w == 1.0):  # unit weights: the weighted residual is the residual
            self.b, self.sqrt_w = self.e, None
        self.cost = self.squared = np.inf  # weighted cost, and the plain ||e||^2

    def evaluate(self, conf, q):
        conf.q = q  # trusted: the solver keeps q finite and of the right size
        if self.rows is not None:
            conf.kinematics_updated()  # (first: the kernel's CoM, if it computes one, holds)
            self.rows.evaluate(conf)
        else:
            conf.update_kinematics()
        for task, e, J in self.python_views:
            task.compute(conf, e, J)
        if self.scene is not None:
            self.distances = self.scene.distances(conf)
        if self.sqrt_w is not None:
            np.multiply(self.sqrt_w, self.e, out=self.b)
            self.cost = self.b.dot(self.b)
            self.squared = self.e.dot(self.e)
        else:  # (ndarray.dot: a third of the call cost of @ on small vectors)
            self.cost = self.squared = self.e.dot(self.e)
        if self.contact_views:
            for contact, e, J in self.contact_views:
                e[:] = contact.residual(conf, J)
            held = self.ce.dot(self.ce)
            self.cost, self.squared = self.cost + held, self.squared + held
        return self


# Levenberg-Marquardt damping: mu + RESIDUAL_DAMPING * cost, in units of the weighted Hessian
# (a weight 1 per m^2 or rad^2 of residual). mu follows the steps (down when one is accepted,
# up when one is rejected); the residual term keeps far-off steps short and vanishes at the
# goal (one iteration fewer at the median on every benchmark arm). The restart rule: a start
# is abandoned when STALL_STEPS accepted steps did not bring the cost below STALL_RATIO times
# its value before them. Within NEAR_GOAL times the tolerance of the goal, and off the joint
# limits, it is more patient: there the iterations converge only linearly to a near-singular
# solution, and restarts mostly crawl the same way (kinova: 5x fewer targets need over 150
# iterations). On a limit, so near the goal, it is a local minimum: no patience.
MU_START, MU_MIN, MU_MAX = 1e-2, 1e-9, 1e3
STEP_TOLERANCE = 1e-10  # daqp's primal tolerance on a step's box and rows
MU_DECREASE, MU_INCREASE = 1 / 3, 4.0
RESIDUAL_DAMPING = 1e-2
STALL_STEPS, STALL_RATIO = 5, 0.2
NEAR_GOAL, NEAR_STEPS, NEAR_RATIO = 1000, 10, 0.5
# With collisions, a step may close a pair by at most this fraction of its gap to the safety
# distance (the rows are linear, the distance is not: the full gap would overshoot).
COLLISION_STEP_FRACTION = 0.5
COLLISION_TOLERANCE = 1e-4  # m: a solution this far inside the safety distance is rejected
# Each start runs at least this many iterations before the clock may stop it (it converges,
# stalls or fails earlier still): a machine busy elsewhere, or the first call's set-up in a
# new process, cannot end a solve after one iteration. The budget is exceeded by that many
# iterations at most (~0.3 ms on an arm).
MIN_ITERATIONS = 10
TURN = 2.0 * np.pi


def _stalled(history, steps, ratio) -> bool:
    """Whether the last `steps` accepted steps failed to bring the cost below `ratio` times
    its value before them. (The costs decrease, so a stall over NEAR_STEPS at NEAR_RATIO is
    one over STALL_STEPS at STALL_RATIO too: the near-goal test is needed only after it.)"""
    return len(history) > steps and history[-1] > ratio * history[-1 - steps]


class IKSolver:
    """Converged IK for a fixed set of target tasks; set their targets, then ``solve``.

    Everything is allocated once, so solving many targets costs only the iterations.
    Restarts draw from one random stream seeded at construction. Each start runs at least
    ``min_iterations`` iterations before the time budget may end it; ``warm_up()`` takes a
    new process's first-call costs out of the first solve's budget. Every task, contact and
    the collision scene must be built on ``robot`` (or on one loaded alike).
    """

    def __init__(self, robot: Robot, tasks: list[Task], *, position_tolerance: float = 1e-6,
                 orientation_tolerance: float = 1e-5, tolerance: float = 1e-6,
                 time_budget: float = 0.005, max_restarts: int | None = None, seed: int = 0,
                 limits: bool = True, collisions=None, contacts=(), analytic: bool = True,
                 min_iterations: int = MIN_ITERATIONS):
        check_unique_names(tasks)
        for t in tasks:
            if t.selection is not None:
                raise WbikError(f"task {t.name!r} ({type(t).__name__}) cannot be an IK target")
        if not all(tol > 0 for tol in (position_tolerance, orientation_tolerance, tolerance)):
            raise WbikError("IK tolerances must be > 0")
        if not time_budget > 0:
            raise WbikError(f"time_budget must be > 0 s, got {time_budget}")
        if isinstance(min_iterations, bool) or not isinstance(min_iterations, (int, np.integer)) \
                or min_iterations < 1:
            raise WbikError(f"min_iterations must be an integer >= 1, got {min_iterations!r}")
        # every target, contact and the scene on this robot: another robot's frame ids would
        # read other frames here
        robot.check_built_on([*tasks, *contacts, *([collisions] if collisions is not None
                                                   else [])], " (the robot IK solves for)")
        self.robot, self.tasks = robot, list(tasks)
        self.time_budget, self.max_restarts = time_budget, max_restarts
        self.min_iterations = int(min_iterations)
        self.rng = np.random.default_rng(seed)
        self.contacts = list(contacts)
        self.conf = Configuration(robot, frames=[f for t in tasks for f in t.frame_ids]
                                  + [c.frame_id for c in self.contacts])
        nv = robot.nv
        self.sqrt_w = np.concatenate([np.sqrt(t.weight) for t in tasks])
        self._sqrt_w_col = self.sqrt_w[:, None]
        self.scene = collisions
        frames = self.conf._frames or ()
        self._buffers = tuple(_Residual(tasks, nv, self.sqrt_w, collisions, self.contacts,
                                        robot.model, frames) for _ in range(2))
        self._tolerances = _tolerances(tasks, position_tolerance, orientation_tolerance,
                                       tolerance)
        for c in self.contacts:
            self._tolerances.append((f"contact/{c.name}", "position_error", position_tolerance))
            if c.type == "surface":
                self._tolerances.append((f"contact/{c.name}", "orientation_error",
                                         orientation_tolerance))
        # Below this squared residual the errors are worth checking: the sum of the squared
        # tolerances, doubled because log6 and the true pose errors differ slightly.
        self._cost_tol = 2 * sum(tol**2 for _, _, tol in self._tolerances)
        # Joints whose range spans a full turn wrap around (the same pose, and no limit to
        # get stuck on); the others bound each step's QP.
        qi, vi = robot.limited_q, robot.limited_v
        turn = (robot.upper - robot.lower) >= 2 * np.pi - 1e-9
        if not limits:
            turn = np.zeros(len(qi), dtype=bool)
            qi, vi = qi[:0], vi[:0]
        self._wrap_q = as_index(qi[turn])
        self._wrap_lower, self._wrap_upper = robot.lower[turn], robot.upper[turn]
        self._q_ref = robot.q0  # the start of the current solve: full turns wrap near it
        self._box_q, self._box_v = as_index(qi[~turn]), as_index(vi[~turn])
        self._box_lower, self._box_upper = robot.lower[~turn], robot.upper[~turn]
        # _finish in the kernel (None on the Python path)
        self._compiled_finish = None if not kernel.active() else kernel.compiled.IKFinish(
            qi[turn].tolist(), self._wrap_lower, self._wrap_upper, qi[~turn].tolist(),
            self._box_lower, self._box_upper)
        self._has_box, self._has_wrap = bool(np.sum(~turn)), bool(np.sum(turn))
        self._lo, self._hi = np.full(nv, -INF), np.full(nv, INF)
        self._q_of_v = np.zeros(nv, dtype=int)  # the q index of each bounded v index
        self._q_of_v[vi[~turn]] = qi[~turn]
        self._lower_v, self._upper_v = np.full(nv, -INF), np.full(nv, INF)
        self._lower_v[vi[~turn]], self._upper_v[vi[~turn]] = self._box_lower, self._box_upper
        self._A = np.zeros((len(self.sqrt_w), nv))
        self._H = np.zeros((nv, nv))
        self._H_diagonal = self._H.reshape(-1)[:: nv + 1]
        self._g = np.zeros(nv)
        # daqp called directly (through the kernel where it can): the box QP is the whole step
        self._daqp = kernel.daqp_solver(primal_tol=STEP_TOLERANCE)
        # the box-only step (H, g, the box and daqp) in one kernel call, where it can
        self._compiled_step = None if not kernel.calls_daqp() else kernel.compiled.IKStep(
            self.sqrt_w, self._q_of_v.tolist(), self._lower_v, self._upper_v, STEP_TOLERANCE,
            kernel.DAQP_EPS_PROX)
        self._no_rows, self._inequalities = np.zeros((0, nv)), np.zeros(nv, dtype=np.intc)
        self._dposv = scipy.linalg.lapack.dposv
        self._unit_weights = bool(np.all(self.sqrt_w == 1.0))
        self._vector_space = robot.model.nq == nv
        self._full_box = (self._vector_space and self._has_box and not self._has_wrap
                          and np.array_equal(qi, np.arange(nv)) and np.array_equal(vi, qi))
        # the closed form of a lone pose target seeds the iteration (where one exists)
        self.analytic = None
        if analytic and len(tasks) == 1 and type(tasks[0]) is FrameTask and limits \
                and collisions is None and not self.contacts:
            from .analytic import seeder

            self.analytic = seeder(robot, robot.model.frames[tasks[0].frame_id].name)

    def _step(self, q, current, mu):
        """The damped Gauss-Newton step (J^T W J + mu I) dq = -J^T W e inside the box (and,
        with a collision scene, under the rows of the pairs in range).

        Without bounded joints: a Cholesky solve (LAPACK's dposv). With them, a box-constrained
        QP (daqp) every time: on arms with tight limits most steps meet a bound (57 % on the
        panda, 73 % on talos's arm), so trying Cholesky first would cost more than it saves.
        """
        D = current.distances  # the collision pairs in range, with a scene
        with_rows = (D is not None and len(D) > 0) or bool(self.contacts)
        if self._compiled_step is not None and self._has_box and not with_rows:
            return self._compiled_step(current.J, current.b, mu, q)
        A = current.J
        if not self._unit_weights:
            A = np.multiply(self._sqrt_w_col, A, out=self._A)
        np.dot(A.T, A, out=self._H)  # np.dot: half the call cost of np.matmul here
        self._H_diagonal += mu
        np.dot(A.T, current.b, out=self._g)
        if not self._has_box and not with_rows:
            _, x, info = self._dposv(self._H, self._g)  # H and g are copied, not overwritten
            return np.negative(x, out=x) if info == 0 else None
        if self._full_box:  # every coordinate bounded, q and v aligned: no indexing
            np.subtract(self._box_lower, q, out=self._lo)
            np.subtract(self._box_upper, q, out=self._hi)
        else:  # q gathered into velocity order; free coordinates keep their +-INF bounds
            qv = q[self._q_of_v]
            np.subtract(self._lower_v, qv, out=self._lo)
            np.subtract(self._upper_v, qv, out=self._hi)
        if not with_rows:
            return self._daqp(self._H, self._g, self._no_rows, self._hi, self._lo,
                              self._inequalities)
        # rows @ dq >= -fraction (d - d_s): no pair closes more than that share of its gap;
        # contacts: CE dq = -ce (daqp's sense 5: an equality)
        rows, lower, upper = [self._no_rows], [self._lo], [self._hi]
        if D is not None and len(D):
            rows.append(D.rows)
            lower.append(-COLLISION_STEP_FRACTION * (D.d - self.scene.safety_distance))
            upper.append(np.full(len(D), INF))
        if self.contacts:
            rows.append(current.CE)
            lower.append(-current.ce)
            upper.append(-current.ce)
        lower, upper = np.concatenate(lower), np.concatenate(upper)
        sense = np.zeros(len(lower), dtype=np.intc)
        sense[len(lower) - len(current.ce):] = 5
        return self._daqp(self._H, self._g, np.vstack(rows), upper, lower, sense)

    def _clear(self, q) -> tuple[bool, float | None]:
        """Whether q keeps every pair at the safety distance (and the smallest distance)."""
        if self.scene is None:
            return True, None
        D = self.scene.distances(self.conf)  # conf is at q (see _residuals)
        if not len(D):
            return True, None
        d = float(np.min(D.d))
        return d >= self.scene.safety_distance - COLLISION_TOLERANCE, d

    def _finish(self, q):
        """The returned q: each full-turn joint at its whole-turn representative nearest the
        start (the same pose; inside the range, which spans a turn or more: the nearest
        inside it when the nearest overall is not), and the round-off of the box steps
        (~1e-10) clipped, so q is inside the limits exactly. During the iterations neither
        matters: FK is periodic and the box QP sees q."""
        if self._compiled_finish is not None:
            return self._compiled_finish(q, self._q_ref)
        q = q.copy()
        if self._has_wrap:
            ref, lo, hi = self._q_ref[self._wrap_q], self._wrap_lower, self._wrap_upper
            w = ref + np.remainder(q[self._wrap_q] - ref + np.pi, TURN) - np.pi
            w -= TURN * np.maximum(np.ceil((w - hi) / TURN), 0.0)
            w += TURN * np.maximum(np.ceil((lo - w) / TURN), 0.0)
            q[self._wrap_q] = np.minimum(np.maximum(w, lo), hi)
        if self._has_box:
            q[self._box_q] = np.minimum(np.maximum(q[self._box_q], self._box_lower),
                                        self._box_upper)
        return q

    def _on_a_limit(self, q) -> bool:
        """Whether a bounded joint sits on one of its limits (to the box QP's tolerance)."""
        if not self._has_box:
            return False
        qb = q[self._box_q]
        return bool((qb <= self._box_lower + 1e-9).any() or (qb >= self._box_upper - 1e-9).any())

    def _residuals(self, q):
        """The q to return (finished) and each task's errors() there."""
        q = self._finish(q)
        conf = self.conf
        conf.q = q  # (conf may hold the last, rejected, trial)
        conf.update_kinematics()
        residuals = {t.name: t.errors(conf) for t in self.tasks}
        residuals.update({f"contact/{c.name}": c.errors(conf) for c in self.contacts})
        return q, residuals

    def solve(self, q_init: np.ndarray | None = None) -> IKResult:
        """From q_init (default: the robot's default posture), then random restarts."""
        robot, conf = self.robot, self.conf
        model, vector_space, integrate = robot.model, self._vector_space, pin.integrate
        q_start = robot.q0 if q_init is None else conf._checked(q_init)
        self._q_ref = q_start
        current, trial = self._buffers
        clock = time.perf_counter
        t0 = clock()
        deadline = t0 + self.time_budget
        best_q, best_cost = q_start.copy(), np.inf
        if self.contacts:  # each contact holds its pose at q_start (or its phase's pose)
            conf.q = q_start
            conf.update_kinematics()
            for c in self.contacts:
                c.release()
                c.update(0.0)
                c.sync(conf)
        near_goal = NEAR_GOAL * self._cost_tol
        iterations = restarts = 0
        # the starts: the closed form's solutions (nearest q_start first), then q_start
        seeds = []
        if self.analytic is not None:
            exact = self.analytic.solve(self.tasks[0].target, q_start).solutions
            if len(exact):  # the nearest is exact to ~1e-11: checked, it needs no iteration
                q_done, residuals = self._residuals(exact[0])
                if all(residuals[name][key] <= tol for name, key, tol in self._tolerances):
                    return IKResult(q_done, True, residuals, 1, 0, clock() - t0, None,
                                    "analytic")
            seeds = [(q, "analytic") for q in exact]
        seeds.append((q_start, "numerical"))
        q, kind = seeds.pop(0)
        min_iterations = self.min_iterations
        while True:
            current.evaluate(conf, q)
            mu, history = MU_START, [current.cost]
            start_iterations = 0
            while True:
                iterations += 1
                start_iterations += 1
                if current.cost < best_cost:
                    best_q, best_cost = q, current.cost
                if current.squared <= self._cost_tol:
                    q_done, residuals = self._residuals(q)
                    if all(residuals[name][key] <= tol for name, key, tol in self._tolerances):
                        clear, d = self._clear(q_done)
                        if clear:
                            path = kind if kind == "numerical" or len(history) == 1 else \
                                "numerical from an analytic seed"
                            return IKResult(q_done, True, residuals, iterations, restarts,
                                            clock() - t0, d, path)
                        break  # on target but in collision: a new start
                if start_iterations >= min_iterations and clock() > deadline:
                    break
                dq = self._step(q, current, mu + RESIDUAL_DAMPING * current.cost)
                if dq is None:
                    break
                q_new = q + dq if vector_space else integrate(model, q, dq)
                trial.evaluate(conf, q_new)
                full_step = trial.cost < current.cost
                if not full_step:
                    # Too long: try half of it before damping more. That costs no QP and keeps
                    # the Gauss-Newton direction, which more damping turns away from the weak
                    # directions (near-singular targets crawl for many steps otherwise).
                    dq *= 0.5
                    q_new = q + dq if vector_space else integrate(model, q, dq)
                    trial.evaluate(conf, q_new)
                if trial.cost < current.cost:  # accept
                    q, current, trial = q_new, trial, current
                    if full_step:  # trust the linear model more
                        mu = max(mu * MU_DECREASE, MU_MIN)
                    history.append(current.cost)
                    if _stalled(history, STALL_STEPS, STALL_RATIO) and (
                            current.cost >= near_goal or self._on_a_limit(q)
                            or _stalled(history, NEAR_STEPS, NEAR_RATIO)):
                        break  # crawling (a local minimum, a limit): a new start is cheaper
                else:  # reject even the half step: damp more
                    mu *= MU_INCREASE
                    if mu > MU_MAX:
                        break
            if clock() > deadline:
                break
            if seeds:  # the next analytic solution, or q_start after them
                q, kind = seeds.pop(0)
                continue
            if self.max_restarts is not None and restarts >= self.max_restarts:
                break
            restarts += 1
            q, kind = robot.random_configuration(self.rng, base=q_start), "numerical"
        best_q, residuals = self._residuals(best_q)
        return IKResult(best_q, False, residuals, iterations, restarts, clock() - t0,
                        self._clear(best_q)[1])

    def warm_up(self, q_init: np.ndarray | None = None) -> None:
        """Run the solver's paths once, untimed and without drawing restarts: a new process
        pays its first calls' costs (imports, caches, the QP solver's and the closed form's
        set-up) here, not in the next ``solve``'s time budget. The targets are untouched."""
        saved = (self.time_budget, self.max_restarts, self.min_iterations,
                 self.rng.bit_generator.state)
        self.time_budget, self.max_restarts = 1e-9, 0
        self.min_iterations = max(self.min_iterations, 3)  # a step and its trial, at least
        try:
            self.solve(q_init)
        finally:
            self.time_budget, self.max_restarts, self.min_iterations = saved[:3]
            self.rng.bit_generator.state = saved[3]


def solve_ik(robot: Robot, targets, q_init: np.ndarray | None = None, *,
             warm_up: bool = True, **options) -> IKResult:
    """Solve for q achieving every target: a Task, a list of Tasks, or {frame: pose or
    position} (world frame; a pose is an SE3, a 4x4 matrix or (position, quat_wxyz)).

    q_init: the start (default: the robot's default posture); restarts draw the joints at
    random inside their limits and keep the floating base of q_init. Options (IKSolver):
    position_tolerance (m, 1e-6), orientation_tolerance (rad, 1e-5), tolerance (other tasks'
    units, 1e-6), time_budget (s, 0.005), max_restarts (None: until the budget), seed,
    limits (True), collisions (a CollisionScene: no pair may end closer than its safety
    distance; default None), contacts (a list of Contact: each held at its pose at q_init,
    or its first phase's pose), min_iterations (each start's, before the clock may stop it;
    MIN_ITERATIONS). ``warm_up`` (default True): a one-off solve first runs the solver once
    untimed (``IKSolver.warm_up``), so a new process's first-call costs do not eat the
    budget. Full-turn joints (a range of 2 pi or more) come back at the representative
    nearest q_init. Never raises for an unreachable target: the result says "not converged"
    and carries the best residual found.
    """
    solver = IKSolver(robot, make_targets(robot, targets), **options)
    if warm_up:
        solver.warm_up(q_init)
    return solver.solve(q_init)
