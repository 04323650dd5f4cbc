"""Motions drive task targets over time: each tick sets the target and the feed-forward.

Tracking follows the seeds' kinematic trajectory control, dq = J^+ (y*' dt + k_P (y* - y)):
the task's gain is the feedback k_P dt and the path's velocity enters as feed-forward, so
the tracking error stays bounded (and decays) while the target moves.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import WbikError
from ..tasks import (ComTask, FrameTask, PositionTask, PostureTask, RelativeFrameTask,
                     RelativePositionTask, Task)


def feedforward(task: Task, value, velocity) -> np.ndarray:
    """The target's velocity in the task's residual coordinates (per second).

    With e = y - y*, a target moving at y*' makes the step follow
    J dq = -gain e + (1 - gain) y*' dt (the target is set for the end of the tick).
    For a frame, y*' is the target's twist in its own axes (first order in the error).
    """
    if isinstance(task, (FrameTask, RelativeFrameTask)):
        R = value.rotation
        return np.concatenate([R.T @ velocity[:3], R.T @ velocity[3:]])
    if isinstance(task, ComTask):
        return velocity[task.axes]
    if isinstance(task, PostureTask):
        return velocity[task.selection]
    return velocity


class TaskMotion:
    """A path (``sample(t) -> (value, velocity)``) bound to a task's target."""

    def __init__(self, task: Task, path, use_feedforward: bool = True):
        self.task, self.path, self.use_feedforward = task, path, use_feedforward

    def update(self, t: float) -> None:
        value, velocity = self.path.sample(t)
        self.task.set_target(value)
        if self.use_feedforward:
            self.task.feedforward = feedforward(self.task, value, velocity)


class OnlineMotion:
    """A velocity-, acceleration- and jerk-limited target that follows goals as they come
    (ruckig's online trajectory generation, one step per tick).

    Works on positions (PositionTask, ComTask, RelativePositionTask) and on poses (FrameTask):
    a pose's rotation is generated as a rotation vector relative to the orientation held when
    the goal was set, so it too moves along the shortest arc. ``schedule`` lists (time, goal)
    pairs; ``set_goal`` sets one at any time from a script.
    """

    def __init__(self, task: Task, dt: float, max_velocity, max_acceleration, max_jerk,
                 schedule=()):
        from ruckig import InputParameter, OutputParameter, Ruckig

        if not isinstance(task, (FrameTask, PositionTask, ComTask, RelativePositionTask)):
            raise WbikError(f"online motion drives frame and position targets, not "
                            f"{type(task).__name__}")
        self.task = task
        self.pose = isinstance(task, FrameTask)
        n = 6 if self.pose else 3
        limits = []
        for name, value in (("max_velocity", max_velocity),
                            ("max_acceleration", max_acceleration), ("max_jerk", max_jerk)):
            v = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
            if not np.all(np.isfinite(v)) or np.any(v <= 0):
                raise WbikError(f"online motion {name} must be > 0 and finite")
            limits.append(v)
        self._otg, self._out = Ruckig(n, dt), OutputParameter(n)
        self._in = InputParameter(n)
        self._in.max_velocity, self._in.max_acceleration, self._in.max_jerk = limits
        self._anchor = None
        self.schedule = sorted(schedule, key=lambda item: item[0])
        self._started = False

    def _coordinates(self, value) -> np.ndarray:
        if not self.pose:
            return np.asarray(value, dtype=float)
        return np.concatenate([value.translation, pin.log3(self._anchor.T @ value.rotation)])

    def _value(self, x):
        if not self.pose:
            return np.array(x)
        return pin.SE3(self._anchor @ pin.exp3(np.array(x[3:])), np.array(x[:3]))

    def set_goal(self, goal) -> None:
        """Head for ``goal`` (a pose for a frame task, else a 3-vector), from where it is."""
        if not self._started:
            self._start()
        if self.pose:  # re-anchor the rotation vector at the current orientation
            current = self._value(self._in.current_position)
            self._anchor = current.rotation.copy()
            self._in.current_position = list(self._coordinates(current))
            # angular velocity in the new coordinates: first order, exact at rest
        self._in.target_position = list(self._coordinates(goal))
        self._in.target_velocity = [0.0] * len(self._in.target_position)

    def _start(self) -> None:
        target = self.task.target
        if self.pose:
            self._anchor = target.rotation.copy()
        x = list(self._coordinates(target))
        self._in.current_position, self._in.target_position = x, list(x)
        self._in.current_velocity = [0.0] * len(x)
        self._in.current_acceleration = [0.0] * len(x)
        self._started = True

    def update(self, t: float) -> None:
        if not self._started:
            self._start()
        while self.schedule and self.schedule[0][0] <= t:
            self.set_goal(self.schedule.pop(0)[1])
        self._otg.update(self._in, self._out)
        self._out.pass_to_input(self._in)
        value = self._value(self._out.new_position)
        velocity = np.array(self._out.new_velocity)
        if self.pose:  # the rotation-vector rate is the angular velocity in the anchor's axes
            velocity[3:] = self._anchor @ velocity[3:]
        self.task.set_target(value)
        self.task.feedforward = feedforward(self.task, value, velocity)
