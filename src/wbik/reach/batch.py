"""Batch IK: many targets through ``IKSolver``, in fixed chunks, on any engine, bit for bit.

The targets are rows of one array (a pose: x y z qw qx qy qz; a position: x y z; an
orientation: qw qx qy qz; several tasks: their columns side by side). They are cut into
chunks of ``chunk_size`` rows; chunk k is solved by one ``ChunkSolver`` with its own random
stream (``SeedSequence(seed, spawn_key=(k,))``, for the restarts), each target started from
the solution of its nearest already-solved target *in the same chunk* (when one lies within
``neighbour_radius``; else the default posture). Nothing but the chunk's rows, its index and
the global seed enters a chunk's results, and no time budget does (the restarts are counted,
not timed), so the arrays are the same whichever engine ran the chunks and in which order:
this process, a process pool or Ray actors (``wbik.reach.engines``).

Per target: converged, q, each task's residuals (the errors ``IKSolver`` judges convergence
on), iterations, restarts, the path that converged, the target whose solution seeded it, and
Yoshikawa's manipulability at the returned q: the product of the singular values of the
targets' stacked Jacobian (a frame: its 6 x nv Jacobian in its own axes; a position: the
point's 3 x nv Jacobian; an orientation: the frame's 3 angular rows), sqrt(det(J J^T)) when J
has no more rows than columns.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import pickle
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..errors import WbikError
from ..ik import IKSolver, _tolerances
from ..robot import Robot, load_robot
from ..tasks import FrameTask, OrientationTask, PositionTask, Task

CHUNK_SIZE = 100  # targets per chunk: ~0.1 s of work for an arm with a quarter reachable
RESTARTS = 3  # random restarts per target after the closed form and the start
NEIGHBOUR_RADIUS = 0.1  # m (and m per ORIENTATION_SCALE rad): farther, the default posture
ORIENTATION_SCALE = 0.1  # m per rad in the distance between two targets
PATHS = ("", "analytic", "numerical from an analytic seed", "numerical")  # codes 0..3
WIDTHS = {FrameTask: 7, PositionTask: 3, OrientationTask: 4}  # target columns per task


@dataclass
class Problem:
    """What every chunk solver needs, sent once to each worker: the robot (its kinematic
    model only, no meshes), the target tasks (their targets are overwritten per row), the
    IK options, the seed and the neighbour rule."""

    robot: Robot
    tasks: list[Task]
    options: dict
    seed: int = 0
    neighbours: bool = True
    neighbour_radius: float = NEIGHBOUR_RADIUS

    @property
    def widths(self) -> list[int]:
        return [WIDTHS[type(t)] for t in self.tasks]

    @property
    def residual_names(self) -> list[str]:
        return [f"{name}/{key}" for name, key, _ in self._tolerances()]

    def _tolerances(self):
        o = self.options
        return _tolerances(self.tasks, o.get("position_tolerance", 1e-6),
                           o.get("orientation_tolerance", 1e-5), o.get("tolerance", 1e-6))

    def columns(self) -> list[str]:
        """The names of the target columns, task by task."""
        names = {7: ("x", "y", "z", "qw", "qx", "qy", "qz"), 3: ("x", "y", "z"),
                 4: ("qw", "qx", "qy", "qz")}
        return [f"{t.name}.{c}" for t, w in zip(self.tasks, self.widths) for c in names[w]]

    def dumps(self) -> bytes:
        return pickle.dumps(self, protocol=pickle.HIGHEST_PROTOCOL)


def kinematic_robot(robot: Robot) -> Robot:
    """The robot without its visual and collision geometry: what IK needs, small to send
    (~20 kB for an arm) and quick to unpickle."""
    return dataclasses.replace(robot, visual_model=None, collision_model=None)


def make_problem(robot, tasks_or_frame, width: int | None = None, *, seed: int = 0,
                 max_restarts: int = RESTARTS, neighbours: bool = True,
                 neighbour_radius: float = NEIGHBOUR_RADIUS, position_tolerance: float = 1e-6,
                 orientation_tolerance: float = 1e-5, limits: bool = True,
                 analytic: bool = True) -> Problem:
    """The Problem of ``tasks_or_frame``: a frame name (a pose target for 7 target columns,
    a position for 3) or a list of FrameTask, PositionTask and OrientationTask."""
    if not isinstance(robot, Robot):
        robot = load_robot(robot)
    light = kinematic_robot(robot)
    if isinstance(tasks_or_frame, str):
        if width == 7:
            tasks = [FrameTask(light, tasks_or_frame)]
        elif width == 3:
            tasks = [PositionTask(light, tasks_or_frame)]
        else:
            raise WbikError(f"targets for frame {tasks_or_frame!r} are rows of 7 numbers (x y z "
                            "qw qx qy qz: a pose) or 3 (x y z: a position), not "
                            f"{width}")
    else:
        tasks = [tasks_or_frame] if isinstance(tasks_or_frame, Task) else list(tasks_or_frame)
        if not tasks:
            raise WbikError("batch IK needs at least one target task")
        for t in tasks:
            if type(t) not in WIDTHS:
                raise WbikError(f"task {getattr(t, 'name', t)!r} ({type(t).__name__}): batch "
                                "IK takes FrameTask, PositionTask and OrientationTask targets")
        need = sum(WIDTHS[type(t)] for t in tasks)
        if width is not None and width != need:
            raise WbikError(f"the targets have {width} columns; the tasks "
                            f"{', '.join(t.name for t in tasks)} take {need} "
                            "(a pose 7: x y z qw qx qy qz, a position 3, an orientation 4)")
        tasks = [_on(t, light) for t in tasks]  # the caller's tasks keep their targets
    if isinstance(max_restarts, bool) or not isinstance(max_restarts, (int, np.integer)) \
            or max_restarts < 0:
        raise WbikError(f"max_restarts must be a whole number >= 0, got {max_restarts!r}")
    if isinstance(neighbour_radius, bool) or not (
            isinstance(neighbour_radius, (int, float, np.integer, np.floating))
            and neighbour_radius >= 0):
        raise WbikError(f"neighbour_radius must be >= 0 m, got {neighbour_radius!r}")
    options = dict(position_tolerance=position_tolerance,
                   orientation_tolerance=orientation_tolerance, max_restarts=int(max_restarts),
                   limits=bool(limits), analytic=bool(analytic))
    problem = Problem(light, tasks, options, int(seed), bool(neighbours),
                      float(neighbour_radius))
    IKSolver(problem.robot, tasks, time_budget=math.inf, **options)  # its errors, here
    return problem


def _on(task: Task, light: Robot) -> Task:
    """A copy of ``task`` that refers to ``light`` wherever it refers to a robot (so that
    sending it does not send the robot's meshes)."""
    if hasattr(light, "check_built_on"):  # built on this robot, or one loaded alike
        light.check_built_on([task], " (batch IK)")
    out = task.__class__.__new__(task.__class__)
    for key, value in vars(task).items():
        out.__dict__[key] = light if isinstance(value, Robot) else copy.deepcopy(value)
    return out


def as_targets(targets) -> np.ndarray:
    """Targets as a float array of rows: an (N, D) array (a D-vector: one row), a list of
    rows, or a list of SE3 / an (N, 4, 4) array of poses (turned into x y z qw qx qy qz
    rows)."""
    if isinstance(targets, pin.SE3):
        targets = [targets]
    if isinstance(targets, (list, tuple)) and targets and isinstance(targets[0], pin.SE3):
        targets = np.array([pose_row(T) for T in targets])
    try:
        a = np.asarray(targets, dtype=float)
    except (TypeError, ValueError):
        raise WbikError("targets must be numbers: rows (an N x D array), a list of SE3 or an "
                        "N x 4 x 4 array of poses") from None
    if a.ndim == 3 and a.shape[1:] == (4, 4):
        a = np.array([pose_row(pin.SE3(m)) for m in a]).reshape(-1, 7)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2 or not len(a):
        raise WbikError(f"targets must be rows (an N x D array), got shape {a.shape}")
    if not np.isfinite(a).all():
        bad = int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])
        raise WbikError(f"target {bad} has NaN or infinite values: {a[bad].tolist()}")
    return np.ascontiguousarray(a)


def pose_row(T: pin.SE3) -> np.ndarray:
    """x y z qw qx qy qz of a pose."""
    x, y, z, w = pin.Quaternion(T.rotation).coeffs()
    return np.array([*T.translation, w, x, y, z])


def check_quaternions(targets: np.ndarray, problem: Problem) -> None:
    c = 0
    for t, w in zip(problem.tasks, problem.widths):
        if w in (7, 4):
            quat = targets[:, c + w - 4:c + w]
            norm = np.linalg.norm(quat, axis=1)
            if (norm < 1e-9).any():
                bad = int(np.flatnonzero(norm < 1e-9)[0])
                raise WbikError(f"target {bad}: the quaternion of {t.name!r} is zero "
                                "(w x y z, not all zero)")
        c += w


@dataclass
class ChunkResult:
    """One chunk's arrays (row i: the chunk's target i)."""

    converged: np.ndarray  # bool (n,)
    q: np.ndarray  # (n, nq)
    residuals: np.ndarray  # (n, R)
    iterations: np.ndarray  # int64 (n,)
    restarts: np.ndarray  # int64 (n,)
    manipulability: np.ndarray  # (n,)
    path: np.ndarray  # int8 (n,): index in PATHS
    seeded_by: np.ndarray  # int64 (n,): the row (in the chunk) whose solution seeded, or -1
    seconds: float = field(default=0.0, compare=False)  # time taken (not part of the result)

    FIELDS = ("converged", "q", "residuals", "iterations", "restarts", "manipulability",
              "path", "seeded_by")


class ChunkSolver:
    """Solves chunks of one Problem; built once per worker (the model loaded once)."""

    def __init__(self, problem: Problem | bytes):
        if isinstance(problem, (bytes, bytearray)):
            problem = pickle.loads(problem)
        self.problem = problem
        self.tasks, self.widths = problem.tasks, problem.widths
        self.robot = problem.robot
        self.solver = IKSolver(self.robot, self.tasks, time_budget=math.inf, seed=problem.seed,
                               **problem.options)
        self.keys = [(name, key) for name, key, _ in problem._tolerances()]
        nv = self.robot.nv
        self._J = np.zeros((sum(6 if w == 7 else 3 for w in self.widths), nv))
        self._e3 = np.zeros(3)

    def _set_targets(self, row: np.ndarray) -> None:
        c = 0
        for task, w in zip(self.tasks, self.widths):
            v = row[c:c + w]
            if w == 7:
                task.set_target((v[:3], v[3:]))
            else:
                task.set_target(v)
            c += w

    def features(self, rows: np.ndarray) -> np.ndarray:
        """Points whose Euclidean distance is the targets' distance: positions (m) and, for
        orientations, ORIENTATION_SCALE / sqrt(2) times the rotation matrix (its chordal
        distance is sqrt(2) times the angle for small angles)."""
        out, c = [], 0
        for w in self.widths:
            v = rows[:, c:c + w]
            if w in (7, 3):
                out.append(v[:, :3])
            if w in (7, 4):
                quat = v[:, -4:] / np.linalg.norm(v[:, -4:], axis=1, keepdims=True)
                R = np.array([pin.Quaternion(*qq).toRotationMatrix().reshape(-1)
                              for qq in quat]).reshape(-1, 9)
                out.append(R * (ORIENTATION_SCALE / math.sqrt(2)))
            c += w
        return np.hstack(out)

    def manipulability(self, q: np.ndarray) -> float:
        conf = self.solver.conf
        conf.q = q
        conf.update_kinematics()
        r = 0
        for task, w in zip(self.tasks, self.widths):
            if w == 7:
                self._J[r:r + 6] = conf.frame_jacobian(task.frame_id)
                r += 6
            elif w == 3:
                task.compute(conf, self._e3, self._J[r:r + 3])
                r += 3
            else:
                self._J[r:r + 3] = conf.frame_jacobian(task.frame_id)[3:]
                r += 3
        return float(np.prod(np.linalg.svd(self._J, compute_uv=False)))

    def solve(self, index: int, rows: np.ndarray) -> ChunkResult:
        """Chunk ``index`` (its seed) of the targets ``rows``."""
        import time

        t0 = time.perf_counter()
        rows = np.asarray(rows, dtype=float)
        n, p = len(rows), self.problem
        robot, solver = self.robot, self.solver
        solver.rng = np.random.default_rng(np.random.SeedSequence(p.seed, spawn_key=(index,)))
        out = ChunkResult(np.zeros(n, dtype=bool), np.zeros((n, robot.nq)),
                          np.zeros((n, len(self.keys))), np.zeros(n, dtype=np.int64),
                          np.zeros(n, dtype=np.int64), np.zeros(n), np.zeros(n, dtype=np.int8),
                          np.full(n, -1, dtype=np.int64))
        use_neighbours = p.neighbours and n > 1
        if use_neighbours:
            feats = self.features(rows)
            solved = np.zeros((n, feats.shape[1]))  # features of the converged rows
            solved_rows = np.zeros(n, dtype=np.int64)
            count, radius2 = 0, p.neighbour_radius ** 2
        for i in range(n):
            self._set_targets(rows[i])
            start = None
            if use_neighbours and count:
                d = solved[:count] - feats[i]
                d2 = np.einsum("ij,ij->i", d, d)
                j = int(np.argmin(d2))
                if d2[j] <= radius2:
                    out.seeded_by[i] = solved_rows[j]
                    start = out.q[solved_rows[j]]
            result = solver.solve(start)
            out.converged[i] = result.converged
            out.q[i] = result.q
            out.residuals[i] = [result.residuals[name][key] for name, key in self.keys]
            out.iterations[i], out.restarts[i] = result.iterations, result.restarts
            out.path[i] = PATHS.index(result.path)
            out.manipulability[i] = self.manipulability(result.q)
            if use_neighbours and result.converged:
                solved[count], solved_rows[count] = feats[i], i
                count += 1
        out.seconds = time.perf_counter() - t0
        return out
