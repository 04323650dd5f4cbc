"""Map a validated StackConfig onto the objects a robot script would build by hand."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..configuration import Configuration
from ..constraints import ConfigurationLimit, VelocityLimit
from ..errors import WbikError
from ..robot import Robot, load_robot
from ..solvers import ClassicalSolver, HierarchicalSolver, WeightedSolver
from ..stack import Stack
from ..tasks import (ComTask, DampingTask, FrameTask, OrientationTask, PositionTask,
                     PostureTask, Task)
from ..tasks.frame import as_rotation
from .load import Source, read_config
from .schema import StackConfig, Target


@dataclass
class Setup:
    """Everything a run needs: robot, start configuration, stack, solver and clock."""

    robot: Robot
    configuration: Configuration
    stack: Stack
    solver: WeightedSolver | HierarchicalSolver | ClassicalSolver
    dt: float
    duration: float
    source: str = ""

    @property
    def tasks(self) -> list[Task]:
        return self.stack.tasks


def load_setup(path: str | Path, duration: float | None = None,
               dt: float | None = None) -> Setup:
    """Read, validate and build a task-stack file; overrides replace the file's values."""
    cfg, src = read_config(path)
    if duration is not None:
        cfg.duration = duration
    if dt is not None:
        cfg.dt = dt
    return build_setup(cfg, src)


def build_setup(cfg: StackConfig, src: Source) -> Setup:
    def at(path, fn, *args, **kwargs):
        """Run fn; a user error becomes a ConfigError naming this key path and line."""
        try:
            return fn(*args, **kwargs)
        except WbikError as exc:
            raise src.error(path, str(exc)) from None

    spec = cfg.robot if isinstance(cfg.robot, str) else cfg.robot.model_dump(exclude_none=True)
    if isinstance(spec, dict) and "urdf" in spec and not Path(spec["urdf"]).is_absolute():
        spec["urdf"] = str(Path(src.path).parent / spec["urdf"])  # relative to the YAML file
    robot = at(("robot",), load_robot, spec)

    q = at(("initial", "posture"), robot.posture, cfg.initial.posture or robot.default_posture)
    q = at(("initial", "joints"), robot.set_joints, q, cfg.initial.joints)
    conf = at(("initial",), Configuration, robot, q)

    tasks = []
    for i, t in enumerate(cfg.tasks):
        path = ("tasks", i)
        task = at(path, _make_task, robot, t)
        at(path + ("target",), _set_target, robot, conf, task, getattr(t, "target", None))
        tasks.append(task)

    constraints = []
    if cfg.constraints.velocity_limits.enabled:
        constraints.append(at(("constraints", "velocity_limits"), VelocityLimit, robot,
                              cfg.constraints.velocity_limits.scale))
    if cfg.constraints.joint_limits.enabled:
        constraints.append(at(("constraints", "joint_limits"), ConfigurationLimit, robot,
                              cfg.constraints.joint_limits.margin))
    stack = at(("tasks",), Stack, robot.nv, tasks, constraints, cfg.solver.regularization)
    sv = cfg.solver
    if sv.type == "classical":
        solver = ClassicalSolver(stack, sv.damping)
    elif sv.type == "hierarchical":
        solver = at(("solver", "backend"), HierarchicalSolver, stack, sv.backend,
                    sv.rank_tolerance)
    else:
        solver = at(("solver", "backend"), WeightedSolver, stack, sv.backend)
    return Setup(robot, conf, stack, solver, cfg.dt, cfg.duration, src.path)


def _make_task(robot: Robot, t) -> Task:
    common = {"gain": t.gain, "priority": t.priority}
    if t.name:
        common["name"] = t.name
    if t.type == "frame":
        return FrameTask(robot, t.frame, t.position_weight, t.orientation_weight, **common)
    if t.type == "position":
        return PositionTask(robot, t.frame, t.offset, t.weight, **common)
    if t.type == "orientation":
        return OrientationTask(robot, t.frame, t.weight, **common)
    if t.type == "com":
        return ComTask(robot, t.weight, **common)
    if t.type == "posture":
        return PostureTask(robot, t.weight, **common)
    common.pop("gain")
    return DampingTask(robot, t.weight, **common)


def target_rotation(target: Target) -> np.ndarray | None:
    """The rotation a target states, as a matrix; None if it states none."""
    given = [k for k in ("quat_wxyz", "rotation_vector", "rpy") if getattr(target, k) is not None]
    if len(given) > 1:
        raise WbikError(f"give one rotation, not {' and '.join(given)}")
    if target.quat_wxyz is not None:
        return as_rotation(target.quat_wxyz)
    if target.rotation_vector is not None:
        return pin.exp3(np.array(target.rotation_vector))
    if target.rpy is not None:
        return pin.rpy.rpyToMatrix(np.array(target.rpy))
    return None


def _set_target(robot: Robot, conf: Configuration, task: Task, target: Target | None) -> None:
    """Start from the task's initial value, then apply what the target states."""
    task.set_target_from_configuration(conf)
    if target is None:
        return
    allowed = {
        FrameTask: {"position", "rotation"}, PositionTask: {"position"},
        OrientationTask: {"rotation"}, ComTask: {"position"}, PostureTask: {"posture", "joints"},
    }[type(task)]
    rotation = target_rotation(target)
    stated = {k for k in ("position", "posture", "joints") if getattr(target, k) is not None}
    if rotation is not None:
        stated.add("rotation")
    if stated - allowed:
        raise WbikError(f"a {type(task).__name__} target takes {', '.join(sorted(allowed))}, "
                        f"not {', '.join(sorted(stated - allowed))}")
    if isinstance(task, PostureTask):
        q = robot.posture(target.posture) if target.posture else task.target
        task.set_target(robot.set_joints(q, target.joints or {}))
        return
    position = None if target.position is None else np.array(target.position)
    if isinstance(task, FrameTask):
        pose = task.target
        if position is not None:
            pose.translation = pose.translation + position if target.relative else position
        if rotation is not None:  # relative: about the frame's own axes
            pose.rotation = pose.rotation @ rotation if target.relative else rotation
        task.set_target(pose)
    elif isinstance(task, OrientationTask) and rotation is not None:
        task.set_target(task.target @ rotation if target.relative else rotation)
    elif position is not None:
        task.set_target(task.target + position if target.relative else position)
