"""What the CLI's ``--viz`` calls: task targets as markers, and a real-time replay of a run."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np
import pinocchio as pin

from ..robot import Robot
from .viewer import DEFAULT_FPS, Viewer


def targets_of(tasks: Iterable) -> dict[str, pin.SE3 | np.ndarray]:
    """Task name -> its world target: an SE3 for a frame task, a 3-vector for a position or
    CoM task. Tasks without a drawable world target (posture, damping, orientation) are left
    out."""
    from ..tasks import ComTask, FrameTask, PositionTask

    out: dict[str, pin.SE3 | np.ndarray] = {}
    for task in tasks:
        if isinstance(task, FrameTask):
            out[task.name] = task.target.copy()
        elif isinstance(task, (PositionTask, ComTask)):
            out[task.name] = np.array(task.target, dtype=float)
    return out


class TargetLog:
    """Targets of ``tasks`` at each configuration of a run, for moving targets.

    Take it before the run (the targets at q[0]) and call it after each tick, e.g. as (or
    from) ``wbik.loop.run``'s ``progress(k, ticks)`` callback; ``series()`` then gives
    {name: [target at q[0], at q[1], ...]}, which ``record_html`` and ``live`` animate."""

    def __init__(self, tasks: Iterable):
        self.tasks = list(tasks)
        self.snapshots = [targets_of(self.tasks)]

    def __call__(self, *_args) -> None:
        self.snapshots.append(targets_of(self.tasks))

    def series(self) -> dict[str, list]:
        names = self.snapshots[0].keys()
        return {name: [snap[name] for snap in self.snapshots] for name in names}


def live(robot: Robot, qs: Sequence[np.ndarray], dt: float,
         targets: Mapping[str, object] | None = None, speed: float = 1.0,
         show_collision: bool = False, fps: float = DEFAULT_FPS, wait: float | None = 30.0,
         settle: float = 1.5, open: bool = False, hold: bool = False,
         echo: Callable[[str], None] | None = None, obstacles: Mapping | None = None,
         near: Mapping | None = None, near_geometries: Mapping | None = None,
         balance=None) -> bool:
    """Show a run in a browser in real time, then close the server.

    Starts a viewer on 127.0.0.1, prints its URL through ``echo`` (default: stderr), draws
    the targets (fixed, or per-configuration series that move along), waits up to ``wait``
    s (None: without limit, 0: not at all) for a browser
    page to connect, lets it load the meshes for ``settle`` s, plays qs at ``speed`` times
    real time (at most ``fps`` displays per second) and returns. ``obstacles``, ``near`` and
    ``near_geometries`` are drawn, moved and coloured as ``record_html`` does (see
    ``collision_view``); ``balance`` (from ``balance_view``) the support polygon, the CoM and
    the contacts, as ``record_html`` does. With ``hold`` it then loads
    the run as a replay animation into the page (Open Controls > Animations) and keeps the
    server up until Ctrl-C. Ctrl-C stops early; the server is always stopped.

    Returns True when the whole run was played, False when interrupted or when no browser
    connected in time.
    """
    say = echo or (lambda msg: print(msg, file=sys.stderr, flush=True))
    qs = [np.asarray(q, dtype=float) for q in qs]
    if not qs:
        return False
    viewer = None
    played = False
    try:
        viewer = Viewer(robot, open=open, show_collision=show_collision, camera=None)
        for name, target in (targets or {}).items():
            viewer.show_target(name, target)
        for name, (shape, pose) in (obstacles or {}).items():
            viewer.show_obstacle(name, shape, pose)
        near_geometries = {name: v for name, v in (near_geometries or {}).items() if any(v)}
        viewer.add_collision_warnings(near_geometries)
        if balance is not None and balance.n != len(qs):
            balance = None  # not this run's
        viewer.show_balance(balance)
        viewer.display(qs[0])
        from .balance import extent
        from .scene import as_matrix, first_target

        viewer.frame([qs[0], qs[-1]], extra_points=[
            as_matrix(first_target(t))[:3, 3] for t in (targets or {}).values()]
            + (extent(balance) if balance is not None else []))
        say(f"wbik: viewer at {viewer.url}")
        if wait is None or wait > 0:
            say("wbik: waiting for a browser to open it"
                + ("" if wait is None else f" (up to {wait:g} s)") + "; Ctrl-C to skip")
            if not viewer.wait_for_browser(wait):
                say("wbik: no browser connected; not playing")
                return False
            time.sleep(settle)
        shown = viewer.animate(qs, dt, speed=speed, fps=fps, targets=targets,
                               obstacles=obstacles, near=near, near_geometries=near_geometries,
                               balance=balance)
        played = True
        say(f"wbik: played {(len(qs) - 1) * dt:g} s of run in {shown} frames")
        if hold:
            from .record import build_animation

            viewer.vis.set_animation(build_animation(viewer, qs, dt, fps, targets, obstacles,
                                                     near, near_geometries, balance),
                                     play=False)
            say("wbik: replay it from the page (Open Controls > Animations); "
                "Ctrl-C to close the viewer")
            while True:
                time.sleep(0.5)
        return True
    except KeyboardInterrupt:
        say("wbik: viewer closed" if played else "wbik: interrupted; viewer closed")
        return played
    finally:
        if viewer is not None:
            viewer.close()
