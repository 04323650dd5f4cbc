"""Batch IK at scale and reachability maps (see docs/reach.md).

- ``batch_ik(robot, tasks_or_frame, targets, ...)``: many targets through ``IKSolver`` in
  fixed chunks, on this process, a process pool or Ray actors; arrays of the results, the
  same bit for bit on every engine; a partial output that ``resume`` completes.
- ``reach_map(robot, frame, grid=..., orientation_count=...)`` or ``poses=...``: the
  reachability of each position; ``pictures.plot_slices``, ``record_map``, ``show_map``.
"""

from .maps import ReachMap, load_map, orientations, parse_range, reach_map, read_poses
from .run import BatchInterrupted, BatchResult, batch_ik
from .store import read_arrays

__all__ = ["batch_ik", "BatchResult", "BatchInterrupted", "reach_map", "ReachMap", "load_map",
           "orientations", "parse_range", "read_poses", "read_arrays"]
