"""Reachability maps: a grid of positions times a set of orientations (or poses from a file)
through ``batch_ik``; the reachability of each position (the fraction of its orientations
reached), slices of it as PNG, and coloured points over the robot in Meshcat.

Targets are ordered position by position (x slowest, z fastest), the orientations of one
position one after the other: a chunk holds a run of neighbouring positions, and each
target starts from its neighbour's solution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import WbikError
from ..robot import Robot, load_robot
from .run import BatchResult, batch_ik

AXES = "xyz"
MAX_TARGETS = 10**8  # beyond, the arrays alone would not fit in memory


def parse_range(text, axis: str = "x") -> np.ndarray:
    """``X0:X1:DX`` (X0, X0 + DX, ... up to X1 included) or one value ``X``; a list
    [x0, x1, dx] or a number likewise. Metres."""
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        parts = [float(text)]
    elif isinstance(text, (list, tuple)):
        parts = list(text)
    else:
        parts = str(text).split(":")
    try:
        values = [float(p) for p in parts]
    except (TypeError, ValueError):
        values = []
    if len(values) not in (1, 3) or not all(math.isfinite(v) for v in values):
        raise WbikError(f"grid {axis}: expected X0:X1:DX (metres, e.g. -0.8:0.8:0.05) or one "
                        f"value, got {text!r}")
    if len(values) == 1:
        return np.array(values)
    x0, x1, dx = values
    if dx <= 0 or x1 < x0:
        raise WbikError(f"grid {axis}: {text!r} needs X1 >= X0 and a step DX > 0")
    n = int(math.floor((x1 - x0) / dx + 1e-9)) + 1
    return np.round(x0 + dx * np.arange(n), 12) + 0.0  # 0.9, not 0.8999999999999998; no -0


def orientations(n: int) -> np.ndarray:
    """n orientations (rows qw qx qy qz): the frame's z axis along n directions spread evenly
    over the sphere (a Fibonacci lattice from straight down to straight up, equal steps in
    height, the golden angle around; n = 1: straight down), its x axis the world's x (or y,
    when z is near x) made orthogonal to it."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise WbikError(f"orientations must be a whole number >= 1, got {n!r}")
    golden = math.pi * (3.0 - math.sqrt(5.0))
    out = []
    for i in range(n):
        z = -1.0 if n == 1 else -1.0 + 2.0 * i / (n - 1)
        r = math.sqrt(max(0.0, 1.0 - z * z))
        d = np.array([r * math.cos(golden * i), r * math.sin(golden * i), z])
        ref = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        x = ref - ref.dot(d) * d
        x /= np.linalg.norm(x)
        R = np.column_stack([x, np.cross(d, x), d])
        qx, qy, qz, qw = pin.Quaternion(R).coeffs()
        out.append([qw, qx, qy, qz])
    return np.array(out)


def read_poses(path: str | Path) -> np.ndarray:
    """Targets from a file: .npy (N x 7, N x 3 or N x 4 x 4), .npz (its ``poses`` or
    ``targets`` array, or its only one), or text (.csv, .txt: rows of 7 or 3 numbers, comma-
    or space-separated; lines starting with # skipped)."""
    path = Path(path)
    if not path.is_file():
        raise WbikError(f"--poses {path}: no such file")
    try:
        if path.suffix == ".npy":
            a = np.load(path, allow_pickle=False)
        elif path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as data:
                key = next((k for k in ("poses", "targets") if k in data.files),
                           data.files[0] if len(data.files) == 1 else None)
                if key is None:
                    raise WbikError(f"--poses {path}: an NPZ with a 'poses' or 'targets' "
                                    f"array, found {', '.join(data.files)}")
                a = data[key]
        else:
            text = path.read_text()
            delimiter = "," if "," in text else None
            a = np.loadtxt(path, delimiter=delimiter, comments="#", ndmin=2)
    except (OSError, ValueError) as exc:
        raise WbikError(f"--poses {path}: cannot read: {exc}") from None
    a = np.asarray(a, dtype=float)
    if a.ndim == 3 and a.shape[1:] == (4, 4):
        from .batch import pose_row

        a = np.array([pose_row(pin.SE3(m)) for m in a]).reshape(-1, 7)
    if a.ndim != 2 or a.shape[1] not in (3, 7) or not len(a):
        raise WbikError(f"--poses {path}: expected rows of 7 numbers (x y z qw qx qy qz) or "
                        f"3 (x y z), or 4 x 4 matrices; got shape {a.shape}")
    return a


@dataclass
class ReachMap:
    """The batch result and, for a grid, its layout: ``grid`` (x, y, z values),
    ``orientations`` (M x 4, wxyz), ``reachability`` (nx, ny, nz): the fraction of the
    orientations (for positions alone: 0 or 1) reached at each position."""

    batch: BatchResult
    frame: str
    grid: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    orientations: np.ndarray | None = None  # None: positions only
    reachability: np.ndarray | None = None
    seconds: float = 0.0
    outputs: dict = field(default_factory=dict)

    @property
    def positions(self) -> np.ndarray:
        """One row per grid position (x slowest, z fastest), or each target's position."""
        if self.grid is None:
            return self.batch.targets[:, :3]
        X, Y, Z = np.meshgrid(*self.grid, indexing="ij")
        return np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])

    @property
    def per_position(self) -> np.ndarray:
        """Reachability of each row of ``positions``."""
        if self.grid is None:
            return self.batch.converged.astype(float)
        return self.reachability.ravel()

    def summary(self) -> dict:
        s = self.batch.summary()
        s["frame"] = self.frame
        if self.grid is not None:
            s["grid"] = {a: [float(v[0]), float(v[-1]), len(v)] for a, v in zip(AXES, self.grid)}
            s["positions"] = int(self.reachability.size)
            s["orientations"] = 0 if self.orientations is None else len(self.orientations)
            s["positions_reached"] = int(np.sum(self.reachability > 0))
            s["positions_reached_fraction"] = float(np.mean(self.reachability > 0))
            s["positions_fully_reached"] = int(np.sum(self.reachability >= 1))
        s["outputs"] = self.outputs
        return s

    def extra(self) -> dict:
        """The map's own arrays, saved beside the rows."""
        if self.grid is None:
            return {}
        out = {"grid_x": self.grid[0], "grid_y": self.grid[1], "grid_z": self.grid[2],
               "reachability": self.reachability}
        if self.orientations is not None:
            out["orientations"] = self.orientations
        return out


def grid_targets(grid, orientation_count: int = 0) -> tuple[np.ndarray, np.ndarray | None]:
    """Rows for a grid (three value arrays) times ``orientation_count`` orientations (0:
    positions only): x y z qw qx qy qz, or x y z."""
    X, Y, Z = np.meshgrid(*grid, indexing="ij")
    P = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    count = len(P) * max(1, orientation_count)
    if count > MAX_TARGETS:
        raise WbikError(f"{count} targets: more than {MAX_TARGETS}; use a coarser grid or fewer "
                        "orientations")
    if not orientation_count:
        return P, None
    Q = orientations(orientation_count)
    m = len(Q)
    return np.hstack([np.repeat(P, m, axis=0), np.tile(Q, (len(P), 1))]), Q


def reach_map(robot, frame: str, grid=None, orientation_count: int = 0, poses=None,
              **options) -> ReachMap:
    """The reachability map of ``frame``: over ``grid`` (three ``parse_range`` values or
    arrays: x, y, z in the world frame, m) times ``orientation_count`` orientations
    (``orientations``; 0: positions only), or over ``poses`` (rows, as ``batch_ik`` takes,
    or a file for ``read_poses``). ``options`` go to ``batch_ik`` (engine, workers,
    address, chunk_size, seed, max_restarts, neighbours, out, resume, progress, ...)."""
    import time

    t0 = time.perf_counter()
    if not isinstance(robot, Robot):
        robot = load_robot(robot)
    robot.frame_id(frame)  # an unknown frame: the error now
    if (grid is None) == (poses is None):
        raise WbikError("a reachability map needs a grid (--grid X0:X1:DX Y0:Y1:DY Z0:Z1:DZ) "
                        "or poses from a file (--poses FILE), not both")
    if poses is not None:
        if orientation_count:
            raise WbikError("--orientations applies to a grid; poses from a file carry their "
                            "own orientations")
        rows = read_poses(poses) if isinstance(poses, (str, Path)) else np.asarray(poses, float)
        values, Q = None, None
    else:
        if len(grid) != 3:
            raise WbikError(f"the grid has 3 ranges (x, y, z), got {len(grid)}")
        values = tuple(parse_range(g, a) if not isinstance(g, np.ndarray) else g
                       for g, a in zip(grid, AXES))
        rows, Q = grid_targets(values, orientation_count)
    meta = {"frame": frame, "map": "grid" if values is not None else "poses"}
    m = ReachMap(batch=None, frame=frame, grid=values, orientations=Q)
    per = 1 if Q is None else len(Q)

    def extra(result: BatchResult) -> dict:  # written with the rows
        if values is None:
            return {}
        m.reachability = _reachability(result.converged, values, per)
        return m.extra()

    m.batch = batch_ik(robot, frame, rows, meta=meta, extra=extra, **options)
    extra(m.batch)
    m.seconds = time.perf_counter() - t0
    return m


def _reachability(converged: np.ndarray, values: tuple, per_position: int) -> np.ndarray:
    shape = tuple(len(v) for v in values)
    return converged.reshape(-1, per_position).mean(axis=1).reshape(shape)


def load_map(path: str | Path) -> ReachMap:
    """The map an NPZ written by ``wbik reach`` (or ``reach_map(..., out=)``) holds, to plot
    or show again (``pictures.plot_slices``, ``record_map``)."""
    from .store import read_arrays

    try:
        arrays, meta = read_arrays(path)
    except (OSError, ValueError) as exc:
        raise WbikError(f"{path}: cannot read: {exc}") from None
    if "frame" not in meta or "converged" not in arrays:
        raise WbikError(f"{path}: not a map written by wbik reach")
    batch = BatchResult(**{k: arrays[k] for k in BatchResult.ROWS},
                        target_columns=meta["target_columns"],
                        residual_columns=meta["residual_columns"], q_columns=meta["q_columns"],
                        robot=meta["robot"], tasks=meta["tasks"], engine=meta.get("engine", ""),
                        workers=meta.get("workers", 0), chunk_size=meta["chunk_size"],
                        chunks=-(-len(arrays["converged"]) // meta["chunk_size"]),
                        seed=meta.get("seed", 0))
    if "reachability" not in arrays:
        return ReachMap(batch, meta["frame"])
    return ReachMap(batch, meta["frame"], (arrays["grid_x"], arrays["grid_y"], arrays["grid_z"]),
                    arrays.get("orientations"), arrays["reachability"])
