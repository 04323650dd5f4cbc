"""``batch_ik``: the chunks of a batch on an engine, gathered into arrays; partial outputs,
resume, progress and Ctrl-C."""

from __future__ import annotations

import hashlib
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import WbikError
from .batch import (CHUNK_SIZE, NEIGHBOUR_RADIUS, PATHS, RESTARTS, ChunkResult, Problem,
                    as_targets, check_quaternions, make_problem)
from .engines import Pool, RayEngine, Serial, cores
from .store import Partial, check_output, partial_folder, write_arrays

ENGINES = ("pool", "ray", "serial")


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C during ``batch_ik``: the workers are stopped, and with an output the finished
    chunks are kept in its partial folder (``resume=True`` completes the run)."""

    def __init__(self, done: int, chunks: int, targets_done: int, targets: int,
                 partial: Path | None):
        super().__init__(f"interrupted after {done} of {chunks} chunks")
        self.done, self.chunks = done, chunks
        self.targets_done, self.targets = targets_done, targets
        self.partial = partial


@dataclass
class BatchResult:
    """One row per target. ``seeded_by``: the row whose solution started this one (a
    neighbour in its chunk), or -1 (the default posture). ``path``: codes into ``PATHS``
    ("" not converged, "analytic", "numerical from an analytic seed", "numerical")."""

    targets: np.ndarray
    converged: np.ndarray
    q: np.ndarray
    residuals: np.ndarray
    iterations: np.ndarray
    restarts: np.ndarray
    manipulability: np.ndarray
    path: np.ndarray
    seeded_by: np.ndarray
    target_columns: list[str]
    residual_columns: list[str]
    q_columns: list[str]
    robot: str
    tasks: list[str]
    engine: str
    workers: int
    chunk_size: int
    chunks: int
    chunks_resumed: int = 0
    targets_resumed: int = 0  # of them, from the partial output (not solved by this call)
    seed: int = 0
    seconds: float = 0.0  # wall time of the call, start-up included
    startup: float = 0.0  # s: the engine started (Ray: ray.init and the actors ready)
    solve_seconds: float = 0.0  # s: from the engine ready to the last chunk in
    shutdown: float = 0.0  # s: the engine stopped (Ray: the actors killed, ray.shutdown)
    chunk_seconds: list[float] = field(default_factory=list)  # each chunk solved now

    ROWS = ("targets", "converged", "q", "residuals", "iterations", "restarts",
            "manipulability", "path", "seeded_by")

    def __len__(self) -> int:
        return len(self.converged)

    @property
    def reachable_fraction(self) -> float:
        return float(np.mean(self.converged))

    @property
    def solve_rate(self) -> float:
        """Targets solved per second of solving (this call's chunks only)."""
        solved = len(self) - self.targets_resumed
        return solved / self.solve_seconds if self.solve_seconds > 0 else math.nan

    def rows(self) -> dict[str, np.ndarray]:
        """The per-target arrays: identical, bit for bit, whichever engine ran them."""
        return {k: getattr(self, k) for k in self.ROWS}

    def meta(self) -> dict:
        return {"robot": self.robot, "tasks": self.tasks, "target_columns": self.target_columns,
                "residual_columns": self.residual_columns, "q_columns": self.q_columns,
                "paths": list(PATHS), "chunk_size": self.chunk_size, "seed": self.seed,
                "engine": self.engine, "workers": self.workers}

    def summary(self) -> dict:
        paths = {name or "not converged": int(np.sum(self.path == i))
                 for i, name in enumerate(PATHS)}
        reached = self.converged
        return {"robot": self.robot, "tasks": self.tasks, "targets": len(self),
                "converged": int(reached.sum()), "reachable_fraction": self.reachable_fraction,
                "paths": paths, "seeded_by_neighbour": int(np.sum(self.seeded_by >= 0)),
                "iterations_median": float(np.median(self.iterations)),
                "restarts_total": int(self.restarts.sum()),
                "manipulability_median": (float(np.median(self.manipulability[reached]))
                                          if reached.any() else None),
                "engine": self.engine, "workers": self.workers, "chunk_size": self.chunk_size,
                "chunks": self.chunks, "chunks_resumed": self.chunks_resumed,
                "targets_resumed": self.targets_resumed,
                "seconds": self.seconds, "startup_seconds": self.startup,
                "solve_seconds": self.solve_seconds, "shutdown_seconds": self.shutdown,
                "solve_rate": self.solve_rate,
                "chunk_seconds_median": (float(np.median(self.chunk_seconds))
                                         if self.chunk_seconds else None)}

    def save(self, path: str | Path, extra=None, meta: dict | None = None):
        """The rows (``rows()``) to .npz or .parquet, with ``extra`` arrays (a dict, or a
        callable of this result giving one) and ``meta``; whole or not at all."""
        if callable(extra):
            extra = extra(self)
        write_arrays(path, self.rows(), {**self.meta(), **(meta or {})}, extra)


def q_columns(robot) -> list[str]:
    m, out = robot.model, []
    for j in range(1, m.njoints):
        out += [m.names[j]] if m.nqs[j] == 1 else [f"{m.names[j]}.{i}" for i in range(m.nqs[j])]
    return out


def fingerprint(problem_bytes: bytes, targets: np.ndarray, chunk_size: int) -> str:
    h = hashlib.sha256(problem_bytes)
    h.update(np.asarray(targets.shape, dtype=np.int64).tobytes())
    h.update(targets.tobytes())
    h.update(str(chunk_size).encode())
    return h.hexdigest()


def batch_ik(robot, tasks_or_frame, targets, *, engine: str = "pool",
             workers: int | None = None, address: str | None = None,
             chunk_size: int = CHUNK_SIZE, seed: int = 0, max_restarts: int = RESTARTS,
             neighbours: bool = True, neighbour_radius: float = NEIGHBOUR_RADIUS,
             position_tolerance: float = 1e-6, orientation_tolerance: float = 1e-5,
             limits: bool = True, analytic: bool = True, out: str | Path | None = None,
             resume: bool = False, progress=None, extra=None,
             meta: dict | None = None) -> BatchResult:
    """Solve IK for every row of ``targets``; arrays of the results, one row per target.

    robot: a Robot or anything ``load_robot`` takes. tasks_or_frame: a frame name (targets
    of 7 columns x y z qw qx qy qz: poses; of 3: positions) or a list of FrameTask,
    PositionTask and OrientationTask (their columns side by side, in order). targets: an
    (N, D) array, a list of SE3 or an (N, 4, 4) array.

    engine: "pool" (``workers`` processes, default every core; 1: this process), "serial"
    (this process) or "ray" (one actor per CPU, ``workers`` of them if given: a local Ray on
    127.0.0.1, or the cluster at ``address``; needs ``pip install 'wbik[ray]'``). The results
    do not depend on the engine nor on the number of workers: each chunk of ``chunk_size``
    targets has its own seed from ``seed`` and its index, and each target starts from the
    solution of its nearest converged predecessor in its chunk within ``neighbour_radius``
    (m; an orientation counts 0.1 m per rad), else from the default posture
    (``neighbours=False``: always from it). Restarts are counted (``max_restarts`` after the
    closed form and the start), never timed. Tolerances, ``limits``, ``analytic``: as in
    ``IKSolver``.

    out: write the result there (.npz; .parquet with pyarrow), with ``extra`` arrays (or a
    callable of the result giving them) and ``meta`` (what ``reach_map`` adds); finished
    chunks are kept meanwhile in ``out.partial/`` (removed once ``out`` is written), which
    ``resume=True`` completes after an interruption or a crash. progress: True (a tqdm bar
    on stderr with the solve rate) or a callable ``(targets done, targets)``.

    Ctrl-C stops the workers and raises ``BatchInterrupted`` (a KeyboardInterrupt) once the
    finished chunks are kept.
    """
    t_call = time.perf_counter()
    if engine not in ENGINES:
        raise WbikError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(
            workers, (int, np.integer)) or workers < 1):
        raise WbikError(f"workers must be a whole number >= 1, got {workers!r}")
    if address is not None and engine != "ray":
        raise WbikError("address is a Ray cluster's: it needs engine='ray'")
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) \
            or chunk_size < 1:
        raise WbikError(f"chunk_size must be a whole number >= 1, got {chunk_size!r}")
    if out is not None:
        out = check_output(out, "out")
    elif resume:
        raise WbikError("resume completes the partial output of an out file: give out")
    rows = as_targets(targets)
    problem = make_problem(robot, tasks_or_frame, rows.shape[1], seed=seed,
                           max_restarts=max_restarts, neighbours=neighbours,
                           neighbour_radius=neighbour_radius,
                           position_tolerance=position_tolerance,
                           orientation_tolerance=orientation_tolerance, limits=limits,
                           analytic=analytic)
    need = sum(problem.widths)
    if rows.shape[1] != need:
        raise WbikError(f"the targets have {rows.shape[1]} columns; the tasks take {need}")
    check_quaternions(rows, problem)
    blob = problem.dumps()
    n = len(rows)
    starts = list(range(0, n, chunk_size))
    chunks = len(starts)
    parts: dict[int, ChunkResult] = {}
    partial = None
    if out is not None:
        partial = Partial(partial_folder(out), fingerprint(blob, rows, chunk_size), chunks,
                          chunk_size, n)
        parts.update(partial.open(resume))
    resumed = len(parts)
    resumed_targets = sum(len(p.converged) for p in parts.values())
    todo = [(k, rows[s:s + chunk_size]) for k, s in enumerate(starts) if k not in parts]
    workers_asked = workers
    if engine == "pool":
        workers = min(workers or cores(), max(1, len(todo)))
    bar = _Progress(None, n, resumed_targets)  # drawn once the workers are forked (no thread
    runner, chunk_seconds = None, []            # of its in this process when they are)
    t_ready = t_end = time.perf_counter()
    try:
        if engine == "ray":
            runner = RayEngine(blob, workers_asked, address)
        elif engine == "serial" or workers == 1 or len(todo) <= 1:
            runner = Serial(blob)
        else:
            runner = Pool(blob, workers, todo[:workers])
            todo = todo[workers:]
        bar = _Progress(progress, n, resumed_targets)
        t_ready = time.perf_counter()
        try:
            for k, result in runner.run(todo):
                parts[k] = result
                chunk_seconds.append(result.seconds)
                if partial is not None:
                    partial.add(k, result)
                bar.update(len(result.converged))
            t_end = time.perf_counter()  # the last chunk in (the engine's shutdown apart)
        except KeyboardInterrupt:
            for k, result in getattr(runner, "drain", lambda: ())():
                parts[k] = result
                if partial is not None:
                    partial.buffer[k] = result
            raise
    except KeyboardInterrupt:
        if partial is not None:
            partial.flush()
        done = len(parts)
        raise BatchInterrupted(done, chunks, sum(len(p.converged) for p in parts.values()), n,
                               partial.folder if partial is not None and partial.kept else None
                               ) from None
    finally:
        bar.close()
        t_close = time.perf_counter()
        if runner is not None:
            runner.close()
        t_close = time.perf_counter() - t_close
        if partial is not None:
            partial.flush()  # also after an error: what is done is kept
    result = _gather(problem, rows, parts, starts, chunk_size)
    result.engine = runner.name
    result.workers = runner.workers
    result.chunks, result.chunks_resumed, result.seed = chunks, resumed, int(seed)
    result.targets_resumed = resumed_targets
    result.startup, result.solve_seconds = runner.startup, t_end - t_ready
    result.shutdown = t_close
    result.chunk_seconds = chunk_seconds
    result.seconds = time.perf_counter() - t_call
    if out is not None:
        result.save(out, extra, meta)
        partial.remove()
    return result


def _gather(problem: Problem, rows: np.ndarray, parts: dict, starts: list,
            chunk_size: int) -> BatchResult:
    fields = {}
    for f in ChunkResult.FIELDS:
        fields[f] = np.concatenate([getattr(parts[k], f) for k in range(len(starts))])
    offsets = np.repeat(np.array(starts, dtype=np.int64),
                        [len(parts[k].converged) for k in range(len(starts))])
    fields["seeded_by"] = np.where(fields["seeded_by"] >= 0, fields["seeded_by"] + offsets, -1)
    return BatchResult(targets=rows, **fields, target_columns=problem.columns(),
                       residual_columns=problem.residual_names,
                       q_columns=q_columns(problem.robot), robot=problem.robot.name,
                       tasks=[t.name for t in problem.tasks], engine="", workers=0,
                       chunk_size=chunk_size, chunks=len(starts))


class _Progress:
    """tqdm on stderr (progress=True), a callable, or nothing."""

    def __init__(self, progress, total: int, initial: int):
        self.bar, self.call, self.done, self.total = None, None, initial, total
        if progress is True:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=initial, unit="target", file=sys.stderr,
                            leave=False, smoothing=0.1, dynamic_ncols=True)
        elif callable(progress):
            self.call = progress

    def update(self, n: int) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
        if self.call is not None:
            self.call(self.done, self.total)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
