"""Meshcat visualisation of wbik runs, served on 127.0.0.1 only.

- ``Viewer(robot)``: a live viewer (``url``, ``display``, ``show_target``, ``show_obstacle``,
  ``animate``, ``close``).
- ``record_html(robot, qs, dt, path)``: one self-contained HTML replay with animation controls.
- ``live(robot, qs, dt, targets)`` and ``targets_of(tasks)``: what ``wbik run --viz`` uses.
- ``collision_view(scene, collision_log)``: a run's obstacles (shapes, poses, near flags) as
  ``record_html`` and ``live`` take them.
- ``balance_view(balance_log, contacts)``: a run's support polygon, CoM and contacts per
  recorded configuration, for ``record_html`` and ``live`` (``balance=``).
"""

from .balance import BalanceView, balance_view
from .live import TargetLog, live, targets_of
from .obstacles import collision_view
from .process import ViewerError
from .record import record_html, sample
from .scene import Shape, as_shape
from .viewer import Viewer

__all__ = ["Viewer", "ViewerError", "Shape", "as_shape", "record_html", "sample", "live",
           "targets_of", "TargetLog", "collision_view", "balance_view", "BalanceView"]
