"""Map a validated StackConfig onto the objects a robot script would build by hand."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..collision.obstacles import Obstacle
from ..collision.scene import CollisionScene
from ..configuration import Configuration
from ..constraints import (CollisionAvoidance, ConfigurationLimit, Contact, Phase,
                           SupportPolygon, VelocityLimit)
from ..errors import ConfigError, UnknownNameError, WbikError, number
from ..motion import Curve, OnlineMotion, PoseSpace, Segment, TaskMotion, VectorSpace, Waypoints
from ..motion.joint import plan_joint_motion
from ..motion.spaces import JointSpace
from ..robot import MOBILE_BASE, Robot, load_robot
from ..solvers import ClassicalSolver, HierarchicalSolver, WeightedSolver
from ..stack import Stack
from ..tasks import (AlignmentTask, CollisionTask, ComTask, DampingTask, DistanceTask,
                     FrameTask, JointCouplingTask, JointLimitTask, LookAtTask, OrientationTask,
                     PositionTask, PostureTask, RelativeAlignmentTask, RelativeFrameTask,
                     RelativePositionTask, RelativeVectorTask, Task, VectorTask)
from ..tasks.frame import as_rotation
from .load import Source, read_config
from .schema import PhaseSpec, StackConfig, Target, clock_problem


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
    motions: list = field(default_factory=list)  # each: update(t) moves its task's target
    monitors: list[Task] = field(default_factory=list)  # reported, not solved for
    notes: list[str] = field(default_factory=list)  # what a user should know about the run
    scene: CollisionScene | None = None  # the watched collision pairs, if any
    contacts: list[Contact] = field(default_factory=list)
    support_polygon: SupportPolygon | None = None

    @property
    def tasks(self) -> list[Task]:
        return self.stack.tasks

    def on_tick(self, t: float, conf: Configuration) -> None:
        """Move every moving target to time t (call before each solve)."""
        for motion in self.motions:
            motion.update(t)


def load_setup(path: str | Path, duration: float | None = None,
               dt: float | None = None) -> Setup:
    """Read, validate and build a task-stack file; overrides replace the file's values."""
    cfg, src = read_config(path)
    for name, value in (("duration", duration), ("dt", dt)):
        if value is not None:  # (the schema's rules: a number > 0, finite, at least 1 us)
            value = _checked(src, f"--{name}", value, low=1e-6)
            setattr(cfg, name, value)
    problem = clock_problem(cfg.duration, cfg.dt)
    if problem:
        given = " and ".join(f"--{n}" for n, v in (("duration", duration), ("dt", dt))
                             if v is not None)
        raise ConfigError(f"{src.path}: {given}: {problem}")
    return build_setup(cfg, src)


def _checked(src: Source, what: str, value, low: float) -> float:
    try:
        return number(value, what, low=low)
    except WbikError as exc:
        raise ConfigError(f"{src.path}: {exc}") from None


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
    # the base's weight is a task (base_motion, below), not part of the robot
    base_weight = spec["mobile_base"].pop("weight") if isinstance(spec, dict) and \
        "mobile_base" in spec else None
    robot = at(("robot",), load_robot, spec)

    q = at(("initial", "posture"), robot.posture, cfg.initial.posture or robot.default_posture)
    q = at(("initial", "joints"), robot.set_joints, q, cfg.initial.joints)
    conf = at(("initial",), Configuration, robot, q)

    scene, motions = None, []
    if cfg.collisions is not None:
        scene, motions = _make_scene(cfg, src, robot, conf, at)
    tasks = []
    for i, t in enumerate(cfg.tasks):
        path = ("tasks", i)
        task = at(path, _make_task, robot, t, scene)
        at(path + ("target",), _set_target, robot, conf, task, getattr(t, "target", None))
        tasks.append(task)
        if t.motion is not None:
            motions.append(at(path + ("motion",), make_motion, robot, conf, task, t.motion,
                              cfg.dt))
    monitors, notes = [], []
    if base_weight is not None and max(base_weight) > 0:
        if robot.mobile_base:  # a regulariser: at the lowest level (the largest priority)
            tasks.append(at(("robot", "mobile_base", "weight"), DampingTask, robot, base_weight,
                            max(t.priority for t in tasks), "base_motion", [MOBILE_BASE]))
        else:
            notes.append("robot.mobile_base.weight: the base is locked (locked_joints): no "
                         "base_motion task")
    if cfg.joint_interpolation is not None:
        # The seeds' joint-space interpolation: the tasks set q_T, a joint path gets there.
        ji = cfg.joint_interpolation
        segment, ik = at(("joint_interpolation",), plan_joint_motion, robot, tasks, conf.q,
                         ji.duration, ji.profile)
        if not ik.converged:
            notes.append("joint_interpolation: the targets were not all reached by IK; the "
                         "path goes to the best configuration found")
        follow = PostureTask(robot, weight=1.0, name="joint_path")
        follow.set_target_from_configuration(conf)
        monitors, tasks = tasks, [follow]
        motions = [m for m in motions if isinstance(m.task, Obstacle)]
        motions.append(TaskMotion(follow, segment))

    constraints = []
    if cfg.constraints.velocity_limits.enabled:
        constraints.append(at(("constraints", "velocity_limits"), VelocityLimit, robot,
                              cfg.constraints.velocity_limits.scale))
    if cfg.constraints.joint_limits.enabled:
        constraints.append(at(("constraints", "joint_limits"), ConfigurationLimit, robot,
                              cfg.constraints.joint_limits.margin))
    if scene is not None and cfg.collisions.hard:
        constraints.append(at(("collisions", "gain"), CollisionAvoidance, scene,
                              cfg.collisions.gain))
        at(("collisions", "gain"), constraints[-1].check_dt, cfg.dt)  # before the run starts
    contacts = [at(("contacts", i), _make_contact, robot, c) for i, c in enumerate(cfg.contacts)]
    names = [c.name for c in contacts]
    for i, name in enumerate(names):
        if names.index(name) != i:
            raise src.error(("contacts", i, "name"), f"two contacts are named {name!r}; give "
                            "each its own name")
    polygon = None
    if cfg.support_polygon is not None:
        sp = cfg.support_polygon
        chosen = contacts
        if sp.contacts is not None:
            unknown = [n for n in sp.contacts if n not in names]
            if unknown:
                raise src.error(("support_polygon", "contacts"), str(UnknownNameError(
                    "contact", unknown[0], names)))
            chosen = [c for c in contacts if c.name in sp.contacts]
        polygon = at(("support_polygon",), SupportPolygon, chosen, sp.margin, sp.gain)
    constraints += contacts + ([polygon] if polygon is not None else [])
    stack = at(("tasks",), Stack, robot.nv, tasks, constraints, cfg.solver.regularization)
    sv = cfg.solver
    if sv.type == "classical":
        solver = at(("solver", "type"), ClassicalSolver, stack, sv.damping)
    elif sv.type == "hierarchical":
        solver = at(("solver", "backend"), HierarchicalSolver, stack, sv.backend,
                    sv.rank_tolerance)
    else:
        solver = at(("solver", "backend"), WeightedSolver, stack, sv.backend)
    return Setup(robot, conf, stack, solver, cfg.dt, cfg.duration, src.path, motions, monitors,
                 notes, scene, contacts, polygon)


def _make_contact(robot: Robot, spec) -> Contact:
    """The contact a spec describes; each phase's position and rotation are in world axes."""
    phases = []
    for k, p in enumerate(spec.phases or [PhaseSpec()]):
        rotation = target_rotation(p)
        if spec.type == "point" and rotation is not None:
            raise WbikError(f"phases[{k}]: a point contact holds a position, not a rotation")
        phases.append(Phase(p.start, p.end, None if p.position is None else
                            np.array(p.position), rotation))
    return Contact(robot, spec.frame, spec.type, phases, spec.points, spec.name)


def _make_scene(cfg: StackConfig, src: Source, robot: Robot, conf: Configuration, at):
    """The collision scene of the ``collisions`` block, and the motions of its obstacles."""
    spec = cfg.collisions
    obstacles, motions = [], []
    for i, o in enumerate(spec.obstacles):
        path = ("collisions", "obstacles", i)
        rotation = at(path, target_rotation, o)
        pose = pin.SE3(np.eye(3) if rotation is None else rotation, np.array(o.position))
        file = o.file
        if file is not None and not Path(file).is_absolute():
            file = str(Path(src.path).parent / file)  # relative to the YAML file
        if o.frame is not None:
            at(path + ("frame",), robot.frame_id, o.frame)
        obstacle = at(path + ("file",) if o.type == "mesh" else path, Obstacle, o.name, o.type,
                      pose, size=o.size, radius=o.radius, length=o.length, normal=o.normal,
                      file=file, scale=o.scale, frame=o.frame)
        obstacles.append(obstacle)
        if o.motion is not None:
            if o.motion.type in ("interpolate", "online"):
                raise src.error(path + ("motion", "type"), "an obstacle moves along "
                                "waypoints, a circle or a figure_eight (it has no target)")
            if o.frame is not None:
                raise src.error(path + ("motion",), "only world obstacles move; a carried "
                                                    "obstacle moves with its frame")
            motions.append(at(path + ("motion",), make_motion, robot, conf, obstacle, o.motion,
                              cfg.dt))
    for key in ("include", "exclude"):
        for j, pair in enumerate(getattr(spec, key)):
            if any(o.name in pair for o in obstacles):
                raise src.error(("collisions", key, j), "include/exclude name robot links; "
                                                        "an obstacle meets every link")
    scene = at(("collisions",), CollisionScene, robot, obstacles,
               self_collision=spec.self_collision, safety_distance=spec.safety_distance,
               influence_distance=spec.influence_distance,
               include=[tuple(p) for p in spec.include], exclude=[tuple(p) for p in spec.exclude],
               exact_meshes=spec.exact_meshes, threads=spec.threads)
    return scene, motions


def _make_task(robot: Robot, t, scene: CollisionScene | None = None) -> Task:
    """The task a spec describes; the spec's fields map one to one onto the constructor
    (a collision task watches the pairs of ``scene``, the ``collisions`` block's)."""
    common = {"gain": t.gain, "priority": t.priority}
    if t.name:
        common["name"] = t.name
    kind = t.type
    if kind == "frame":
        return FrameTask(robot, t.frame, t.position_weight, t.orientation_weight, **common)
    if kind == "position":
        return PositionTask(robot, t.frame, t.offset, t.weight, **common)
    if kind == "orientation":
        return OrientationTask(robot, t.frame, t.weight, **common)
    if kind == "vector":
        return VectorTask(robot, t.frame, t.vector, t.weight, **common)
    if kind == "relative_position":
        return RelativePositionTask(robot, t.frame, t.reference, t.offset, t.reference_offset,
                                    t.weight, **common)
    if kind == "relative_vector":
        return RelativeVectorTask(robot, t.frame, t.reference, t.vector, t.weight, **common)
    if kind == "relative_frame":
        return RelativeFrameTask(robot, t.frame, t.reference, t.position_weight,
                                 t.orientation_weight, **common)
    if kind == "alignment":
        return AlignmentTask(robot, t.frame, t.vector, t.reference, t.weight, **common)
    if kind == "relative_alignment":
        return RelativeAlignmentTask(robot, t.frame, t.other, t.vector, t.other_vector,
                                     t.weight, **common)
    if kind == "com":
        return ComTask(robot, t.weight, axes=t.axes, **common)
    if kind == "posture":
        return PostureTask(robot, t.weight, **common)
    if kind == "joint_limits":
        return JointLimitTask(robot, t.margin, t.weight, **common)
    if kind == "joint_coupling":
        return JointCouplingTask(robot, t.joints, t.offset, t.weight, **common)
    if kind == "distance":
        task = DistanceTask(robot, t.frame, t.other, t.offset, t.other_offset, 0.0, t.weight,
                            **common)
        task.fixed_distance = t.distance  # None: keep the initial distance
        return task
    if kind == "look_at":
        return LookAtTask(robot, t.frame, t.axis, t.offset, t.weight, **common)
    if kind == "collision":
        if scene is None:
            raise WbikError("a collision task needs a `collisions` block (the pairs and "
                            "obstacles it watches)")
        return CollisionTask(scene, t.margin, t.weight, **common)
    common.pop("gain")
    return DampingTask(robot, t.weight, joints=t.joints, **common)


# What a target may state, per task class ("rotation" covers quat_wxyz / rotation_vector / rpy).
_TARGET_KEYS = {
    FrameTask: {"position", "rotation"}, RelativeFrameTask: {"position", "rotation"},
    PositionTask: {"position"}, RelativePositionTask: {"position"}, ComTask: {"position"},
    LookAtTask: {"position"}, OrientationTask: {"rotation"}, VectorTask: {"direction"},
    RelativeVectorTask: {"direction"}, AlignmentTask: {"value"},
    RelativeAlignmentTask: {"value"}, DistanceTask: {"value"},
    PostureTask: {"posture", "joints"},
}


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
    if isinstance(task, DistanceTask) and task.fixed_distance is not None:
        task.set_target(task.fixed_distance)
    if target is None:
        return
    rotation = target_rotation(target)
    stated = {k for k in ("position", "direction", "value", "posture", "joints")
              if getattr(target, k) is not None}
    if rotation is not None:
        stated.add("rotation")
    allowed = _TARGET_KEYS.get(type(task), set())
    if stated - allowed:
        takes = ", ".join(sorted(allowed)) if allowed else "no target"
        raise WbikError(f"a {type(task).__name__} target takes {takes}, "
                        f"not {', '.join(sorted(stated - allowed))}")
    position = None if target.position is None else np.array(target.position)
    if isinstance(task, PostureTask):
        q = robot.posture(target.posture) if target.posture else task.target
        task.set_target(robot.set_joints(q, target.joints or {}))
    elif isinstance(task, (FrameTask, RelativeFrameTask)):
        pose = task.target
        if position is not None:
            pose.translation = pose.translation + position if target.relative else position
        if rotation is not None:  # relative: about the frame's own axes
            pose.rotation = pose.rotation @ rotation if target.relative else rotation
        task.set_target(pose)
    elif rotation is not None:  # orientation
        task.set_target(task.target @ rotation if target.relative else rotation)
    elif position is not None:
        task.set_target(task.target + position if target.relative else position)
    elif target.direction is not None:
        task.set_target(target.direction)
    elif target.value is not None:
        task.set_target(task.target + target.value if target.relative else target.value)


def _space(task: Task):
    if isinstance(task, (FrameTask, RelativeFrameTask, Obstacle)):
        return PoseSpace()
    if isinstance(task, (PositionTask, ComTask, RelativePositionTask, LookAtTask)):
        return VectorSpace()
    if isinstance(task, PostureTask):
        return JointSpace(task.model)
    raise WbikError(f"a {type(task).__name__} target cannot follow a motion; motions drive "
                    "frame, position, CoM, relative position, look-at and posture targets")


def _point(robot, conf, task, initial, spec, relative: bool, frame: str | None):
    """A waypoint or goal as a target value (world frame), resolved at the start."""
    rotation = target_rotation(spec)
    pose_like = isinstance(initial, pin.SE3)
    if rotation is not None and not pose_like:
        raise WbikError(f"a {type(task).__name__} waypoint takes a position, not a rotation")
    F = conf.frame_pose(robot.frame_id(frame)) if frame else pin.SE3.Identity()
    offset = np.zeros(3) if spec.position is None else np.array(spec.position)
    if pose_like:
        p = initial.translation + F.rotation @ offset if relative else \
            (F.act(offset) if spec.position is not None else initial.translation)
        if rotation is None:
            R = initial.rotation
        else:
            R = initial.rotation @ rotation if relative else F.rotation @ rotation
        return pin.SE3(R, p)
    if spec.position is None:
        return initial.copy()
    return initial + F.rotation @ offset if relative else F.act(offset)


def make_motion(robot: Robot, conf: Configuration, task: Task, spec, dt: float):
    """The motion a spec describes, starting from the task's initial value (its target
    stated under ``target`` becomes the goal of interpolate and online motions)."""
    space = _space(task)
    goal = space.copy(task.target)
    if not isinstance(task, Obstacle):  # an obstacle starts where it is placed
        task.set_target_from_configuration(conf)
    initial = space.copy(task.target)
    if spec.type == "interpolate":
        path = Segment(space, initial, goal, spec.duration, spec.profile)
        return TaskMotion(task, _Delayed(path, spec.start), spec.feedforward)
    if spec.type == "waypoints":
        points = [(_point(robot, conf, task, initial, w, spec.relative, spec.frame), w.duration,
                   w.profile or spec.profile) for w in spec.waypoints]
        return TaskMotion(task, Waypoints(space, initial, points, spec.cyclic), spec.feedforward)
    if spec.type in ("circle", "figure_eight"):
        if isinstance(space, JointSpace):
            raise WbikError("circles and figure-eights move positions and poses, not postures")
        return TaskMotion(task, Curve(spec.type, initial, spec.radius, spec.period, spec.normal,
                                      spec.ramp), spec.feedforward)
    schedule = [(0.0, goal)] + [
        (g.time, _point(robot, conf, task, initial, g, g.relative, None)) for g in spec.goals]
    return OnlineMotion(task, dt, spec.max_velocity, spec.max_acceleration, spec.max_jerk,
                        schedule)


class _Delayed:
    """A path that sets off ``start`` seconds into the run."""

    def __init__(self, path, start: float):
        self.path, self.start = path, start

    def sample(self, t: float):
        return self.path.sample(t - self.start)
