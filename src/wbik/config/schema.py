"""The YAML task-stack schema: typed, with defaults and units; validated before anything runs.

Every key is documented in docs/config.md. Unknown keys are errors (a typo never passes
silently).
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Literal, Union

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, StrictBool
from pydantic_core import PydanticCustomError

from ..errors import LARGEST, SMALLEST, shorten

# Numbers: a YAML int or float, not a boolean (``dt: true`` is not a 1 s tick) nor a quoted
# string, finite, not subnormal, of magnitude at most LARGEST; then each key's own range.
OWN_ERRORS = ("number_type", "number_range", "robot_name", "too_small", "clock")


def _number(value):
    if isinstance(value, bool):
        raise PydanticCustomError("number_type", "expected a number, got the boolean {value}",
                                  {"value": str(value).lower()})
    if isinstance(value, str):
        raise PydanticCustomError(
            "number_type", "input should be a valid number, not the string {value} (write "
            "numbers without quotes)", {"value": shorten(value)})
    if isinstance(value, float) and not math.isfinite(value):
        raise PydanticCustomError("finite_number", "Input should be a finite number")
    if isinstance(value, int) and abs(value) > LARGEST or isinstance(value, float) and (
            abs(value) > LARGEST or 0 < abs(value) < SMALLEST):
        if abs(value) > LARGEST:
            raise PydanticCustomError("number_range", "expected a number of magnitude at most "
                                      "{largest}, got {value}",
                                      {"largest": f"{LARGEST:g}", "value": shorten(value)})
        raise PydanticCustomError("number_range", "got {value}, a subnormal number (below "
                                  "{smallest} in magnitude: too small to hold full "
                                  "precision); write 0 or a normal number",
                                  {"smallest": f"{SMALLEST:.3g}", "value": shorten(value)})
    return value


def _integer(value):
    if isinstance(value, bool):
        raise PydanticCustomError("number_type", "expected an integer, got the boolean {value}",
                                  {"value": str(value).lower()})
    if isinstance(value, str):
        raise PydanticCustomError("number_type", "input should be a valid integer, not the "
                                  "string {value}", {"value": shorten(value)})
    return value


def _at_least(low: float, unit: str):
    """A positive quantity that must also be at least ``low`` (a time: 1 us)."""
    def check(value: float) -> float:
        if value < low:
            raise PydanticCustomError("too_small", "expected at least {low} {unit}, got {value}",
                                      {"low": f"{low:g}", "unit": unit, "value": f"{value:g}"})
        return value
    return AfterValidator(check)


_NUMBER = BeforeValidator(_number)
Finite = Annotated[float, _NUMBER, Field(allow_inf_nan=False)]
NonNegative = Annotated[float, _NUMBER, Field(allow_inf_nan=False, ge=0.0)]
Positive = Annotated[float, _NUMBER, Field(allow_inf_nan=False, gt=0.0)]
# a time that must be > 0: at least a microsecond (below, rates and velocities overflow)
Seconds = Annotated[float, _NUMBER, Field(allow_inf_nan=False, gt=0.0), _at_least(1e-6, "s")]
Vector3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Quaternion = Annotated[list[Finite], Field(min_length=4, max_length=4)]
Weight = Union[NonNegative, Annotated[list[NonNegative], Field(min_length=1)]]
Gain = Annotated[float, _NUMBER, Field(allow_inf_nan=False, gt=0.0, le=1.0)]
Priority = Annotated[int, BeforeValidator(_integer), Field(ge=0, le=1_000_000)]
Threads = Annotated[int, BeforeValidator(_integer), Field(ge=1, le=256)]
Bool = StrictBool  # true or false, not 1 or "yes" (YAML's yes/no/on/off are booleans)

# A robot given by name: a registry or example-robot-data name, never a path (``../..``
# would load any YAML file as a registry entry); a URDF is a path ending in .urdf.
_PLAIN_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,99}")


def _robot_name(urdf_ok: bool):
    def check(value: str) -> str:
        if urdf_ok and value.endswith(".urdf"):
            return value
        if not _PLAIN_NAME.fullmatch(value) or ".." in value:
            raise PydanticCustomError(
                "robot_name", "{value} is not a robot name: a registry or example-robot-data "
                "name (`wbik robots` lists them) is letters, digits and _ - . + (no '/', no "
                "'..'); a URDF is a path ending in .urdf (or robot.urdf: PATH)",
                {"value": shorten(value)})
        return value
    return AfterValidator(check)


# The clock: at least one tick, at most MAX_TICKS (a run keeps every tick's q and errors).
MAX_TICKS = 1_000_000


def clock_problem(duration: float, dt: float) -> str | None:
    """What is wrong with running ``duration`` s in ticks of ``dt`` s, or None."""
    ticks = duration / dt
    if ticks < 0.5:
        return (f"duration {duration:g} s is shorter than half a tick (dt {dt:g} s): the run "
                "would have no tick")
    if ticks > MAX_TICKS + 0.5:
        return (f"duration {duration:g} s in ticks of dt {dt:g} s is {ticks:.3g} ticks, more "
                f"than {MAX_TICKS}: use a longer dt or a shorter duration")
    return None


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


def _three(positive: bool):
    """One number stands for all three (vx, vy, wz); a list is checked as it is."""
    def broadcast(value):
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            return value
        if not math.isfinite(value) or value < 0 or (positive and value == 0) or \
                abs(value) > LARGEST:
            raise PydanticCustomError("number_out_of_range", "expected one finite number "
                                      f"{'>' if positive else '>='} 0 or three")
        return [value] * 3
    return BeforeValidator(broadcast)


def _mobile_base(value):
    """true: a mobile base with the defaults; false: none."""
    return {} if value is True else None if value is False else value


Speed = Positive
PerBaseAxis = Field(min_length=3, max_length=3)


class MobileBaseSpec(Strict):
    """A planar base (x, y, yaw) under a fixed-base robot: the root joint ``mobile_base``."""

    # m/s, m/s, rad/s in the base's own axes: 1 number for all three, or [vx, vy, wz]
    max_velocity: Annotated[list[Speed], PerBaseAxis, _three(True)] | None = None  # [0.5, 0.5, 1]
    # > 0: a damping task ``base_motion`` weighs the base's velocity (1 number or 3)
    weight: Annotated[list[NonNegative], PerBaseAxis, _three(False)] = [0.0] * 3


class RobotSpec(Strict):
    name: Annotated[str, _robot_name(False)] | None = None
    urdf: str | None = None
    package_dirs: list[str] = []
    srdf: str | None = None
    floating_base: Bool = False
    mobile_base: Annotated[MobileBaseSpec | None, BeforeValidator(_mobile_base)] = None
    locked_joints: list[str] | None = None


class Target(Strict):
    """Where a task should go. Parts left out are held at their initial value."""

    relative: Bool = False  # position/rotation are offsets from the initial value
    position: Vector3 | None = None  # m, world axes
    quat_wxyz: Quaternion | None = None
    rotation_vector: Vector3 | None = None  # rad, axis * angle
    rpy: Vector3 | None = None  # rad, roll-pitch-yaw convenience (converted at once)
    direction: Vector3 | None = None  # vector tasks: a direction (normalised)
    value: Finite | None = None  # alignment: the cosine (1 aligned); distance: metres
    posture: str | None = None  # posture task: a named posture of the robot
    joints: dict[str, Finite] | None = None  # posture task: joint values over the posture


class Waypoint(Strict):
    """A pose or position to pass; rotation parts only for frame tasks."""

    position: Vector3 | None = None
    quat_wxyz: Quaternion | None = None
    rotation_vector: Vector3 | None = None
    rpy: Vector3 | None = None
    duration: Seconds  # s, to get here from the previous point
    profile: str | None = None  # default: the motion's profile


class InterpolateMotion(Strict):
    """Task-space interpolation from the initial value to the target."""

    type: Literal["interpolate"]
    duration: Seconds  # s
    profile: str = "minimum_jerk"
    start: NonNegative = 0.0  # s, when to set off
    feedforward: Bool = True


class WaypointsMotion(Strict):
    type: Literal["waypoints"]
    waypoints: Annotated[list[Waypoint], Field(min_length=1)]
    relative: Bool = False  # waypoints are offsets from the initial value
    frame: str | None = None  # waypoints in this frame's axes (its pose at t = 0)
    profile: str = "minimum_jerk"
    cyclic: Bool = False  # back to the start, and again
    feedforward: Bool = True


class CurveMotion(Strict):
    type: Literal["circle", "figure_eight"]
    radius: Positive  # m
    period: Seconds  # s per lap
    normal: Vector3 = [0.0, 0.0, 1.0]  # the plane's normal, world axes
    ramp: NonNegative = 0.5  # s of smooth start from rest
    feedforward: Bool = True


class Goal(Strict):
    time: NonNegative  # s: when this goal is set
    relative: Bool = False
    position: Vector3 | None = None
    quat_wxyz: Quaternion | None = None
    rotation_vector: Vector3 | None = None
    rpy: Vector3 | None = None


class OnlineMotionSpec(Strict):
    """Jerk-limited following of goals that change during the run (ruckig)."""

    type: Literal["online"]
    max_velocity: Weight  # m/s (rad/s for the rotation part): 1 number or one per axis
    max_acceleration: Weight
    max_jerk: Weight
    goals: list[Goal] = []


MotionSpec = Annotated[Union[InterpolateMotion, WaypointsMotion, CurveMotion, OnlineMotionSpec],
                       Field(discriminator="type")]
MOTION_TYPES = ("interpolate", "waypoints", "circle", "figure_eight", "online")


class TaskBase(Strict):
    name: str | None = None
    gain: Gain = 1.0
    priority: Priority = 0
    motion: MotionSpec | None = None  # how the target moves; default: it is set at once


class FrameTaskSpec(TaskBase):
    type: Literal["frame"]
    frame: str
    position_weight: Weight = 1.0
    orientation_weight: Weight = 1.0
    target: Target = Target()


class PositionTaskSpec(TaskBase):
    type: Literal["position"]
    frame: str
    offset: Vector3 = [0.0, 0.0, 0.0]  # m, in the frame's axes
    weight: Weight = 1.0
    target: Target = Target()


class OrientationTaskSpec(TaskBase):
    type: Literal["orientation"]
    frame: str
    weight: Weight = 1.0
    target: Target = Target()


class ComTaskSpec(TaskBase):
    type: Literal["com"]
    weight: Weight = 1.0
    axes: Annotated[str, Field(pattern=r"^[xyz]{1,3}$")] = "xyz"  # e.g. "xy"
    target: Target = Target()


class VectorTaskSpec(TaskBase):
    type: Literal["vector"]
    frame: str
    vector: Vector3 = [0.0, 0.0, 1.0]  # in the frame's axes
    weight: Weight = 1.0
    target: Target = Target()


class RelativePositionTaskSpec(TaskBase):
    type: Literal["relative_position"]
    frame: str
    reference: str
    offset: Vector3 = [0.0, 0.0, 0.0]  # m, in frame's axes
    reference_offset: Vector3 = [0.0, 0.0, 0.0]  # m, in reference's axes
    weight: Weight = 1.0
    target: Target = Target()


class RelativeVectorTaskSpec(TaskBase):
    type: Literal["relative_vector"]
    frame: str
    reference: str
    vector: Vector3 = [0.0, 0.0, 1.0]
    weight: Weight = 1.0
    target: Target = Target()


class RelativeFrameTaskSpec(TaskBase):
    type: Literal["relative_frame"]
    frame: str
    reference: str
    position_weight: Weight = 1.0
    orientation_weight: Weight = 1.0
    target: Target = Target()


class AlignmentTaskSpec(TaskBase):
    type: Literal["alignment"]
    frame: str
    vector: Vector3 = [0.0, 0.0, 1.0]  # in the frame's axes
    reference: Vector3 = [0.0, 0.0, 1.0]  # world direction
    weight: Weight = 1.0
    target: Target = Target(value=1.0)


class RelativeAlignmentTaskSpec(TaskBase):
    type: Literal["relative_alignment"]
    frame: str
    other: str
    vector: Vector3 = [0.0, 0.0, 1.0]
    other_vector: Vector3 = [0.0, 0.0, 1.0]
    weight: Weight = 1.0
    target: Target = Target(value=1.0)


class JointLimitTaskSpec(TaskBase):
    type: Literal["joint_limits"]
    margin: Positive = 0.1  # rad or m
    weight: Weight = 1.0


class JointCouplingTaskSpec(TaskBase):
    type: Literal["joint_coupling"]
    joints: dict[str, Finite]  # joint -> coefficient c_i in sum c_i q_i = offset
    offset: Finite = 0.0
    weight: Weight = 1.0


class DistanceTaskSpec(TaskBase):
    type: Literal["distance"]
    frame: str
    other: str
    offset: Vector3 = [0.0, 0.0, 0.0]
    other_offset: Vector3 = [0.0, 0.0, 0.0]
    distance: NonNegative | None = None  # m; default: the initial distance
    weight: Weight = 1.0


class LookAtTaskSpec(TaskBase):
    type: Literal["look_at"]
    frame: str
    axis: Vector3 = [1.0, 0.0, 0.0]  # the line of sight, in the frame's axes
    offset: Vector3 = [0.0, 0.0, 0.0]  # the eye, in the frame's axes
    weight: Weight = 1.0
    target: Target  # position: the world point to look at


class PostureTaskSpec(TaskBase):
    type: Literal["posture"]
    weight: Weight = 1e-3
    target: Target = Target()


class CollisionTaskSpec(TaskBase):
    """The soft collision penetration over the pairs of the ``collisions`` block."""

    type: Literal["collision"]
    margin: Positive = 0.05  # m, at most the influence distance
    weight: Weight = 1.0


class DampingTaskSpec(TaskBase):
    type: Literal["damping"]
    weight: Weight = 1e-6
    joints: Annotated[list[str], Field(min_length=1)] | None = None  # names or globs; all


TASK_SPECS = (FrameTaskSpec, PositionTaskSpec, OrientationTaskSpec, VectorTaskSpec,
              RelativePositionTaskSpec, RelativeVectorTaskSpec, RelativeFrameTaskSpec,
              AlignmentTaskSpec, RelativeAlignmentTaskSpec, ComTaskSpec, PostureTaskSpec,
              DampingTaskSpec, JointLimitTaskSpec, JointCouplingTaskSpec, DistanceTaskSpec,
              LookAtTaskSpec, CollisionTaskSpec)
TaskSpec = Annotated[Union[TASK_SPECS], Field(discriminator="type")]
TASK_TYPES = tuple(spec.model_fields["type"].annotation.__args__[0] for spec in TASK_SPECS)


class JointLimitsSpec(Strict):
    enabled: Bool = True
    margin: NonNegative = 0.0  # rad or m kept away from each limit


class VelocityLimitsSpec(Strict):
    enabled: Bool = True
    scale: Positive = 1.0  # fraction of the URDF velocity limits


class ConstraintsSpec(Strict):
    joint_limits: JointLimitsSpec = JointLimitsSpec()
    velocity_limits: VelocityLimitsSpec = VelocityLimitsSpec()


class SolverSpec(Strict):
    type: Literal["weighted", "hierarchical", "classical"] = "weighted"
    backend: str = "daqp"  # daqp, proxsuite, or any qpsolvers name (weighted, hierarchical)
    regularization: NonNegative = 1e-9  # lambda ||dq||^2 in each QP
    damping: NonNegative = 1e-6  # classical: lambda of the damped pseudo-inverse
    rank_tolerance: Annotated[float, _NUMBER, Field(gt=0.0, lt=1.0)] = 1e-9  # hierarchical


class JointInterpolationSpec(Strict):
    """Seeds' joint-space interpolation: IK for the targets, then a straight joint path."""

    duration: Seconds  # s
    profile: str = "minimum_jerk"


class InitialSpec(Strict):
    posture: str | None = None  # a named posture; default: the robot's default posture
    joints: dict[str, Finite] = {}  # joint values over that posture


NamePair = Annotated[list[str], Field(min_length=2, max_length=2)]


class ObstacleSpec(Strict):
    """An obstacle: a shape with a pose, in the world or carried by a robot frame."""

    name: str
    type: Literal["box", "sphere", "cylinder", "capsule", "plane", "mesh"]
    size: Annotated[list[Positive], Field(min_length=3, max_length=3)] | None = None  # box, m
    radius: Positive | None = None  # sphere, cylinder, capsule: m
    length: Positive | None = None  # cylinder, capsule: m, along the shape's z axis
    normal: Vector3 = [0.0, 0.0, 1.0]  # plane: world axes; the solid side is opposite
    file: str | None = None  # mesh: path (relative to the YAML file)
    scale: Positive | Annotated[list[Positive], Field(min_length=3, max_length=3)] = 1.0
    frame: str | None = None  # carried by this robot frame; pose in its axes
    position: Vector3 = [0.0, 0.0, 0.0]  # m
    quat_wxyz: Quaternion | None = None
    rotation_vector: Vector3 | None = None
    rpy: Vector3 | None = None
    motion: MotionSpec | None = None  # the obstacle moves (world obstacles)


class CollisionsSpec(Strict):
    """Collision avoidance: self-collision pairs and obstacles."""

    model_config = ConfigDict(extra="forbid", populate_by_name=True)

    self_collision: Bool = Field(True, alias="self")  # watch the robot's own pairs
    safety_distance: NonNegative = 0.01  # m: d_s, no pair closer
    influence_distance: Positive = 0.05  # m: d_i > d_s, pairs farther are not constrained
    gain: Positive = 1.0  # m/s: closing speed allowed at d_i (velocity damper)
    hard: Bool = True  # the damper rows; false: no constraint (a `collision` task's cost)
    exact_meshes: Bool = False  # distances on the meshes instead of their convex hulls
    threads: Threads | None = None  # threads for Coal's queries (none: 2, at most the cores)
    include: list[NamePair] = []  # [link_a, link_b] pairs (globs) always watched
    exclude: list[NamePair] = []  # [link_a, link_b] pairs (globs) never watched
    obstacles: list[ObstacleSpec] = []


class PhaseSpec(Strict):
    """A time span during which a contact holds, and the pose it holds (default: where the
    frame is when the phase starts)."""

    start: NonNegative = 0.0  # s
    end: Seconds | None = None  # s; none: to the end of the run
    position: Vector3 | None = None  # m, world
    quat_wxyz: Quaternion | None = None  # surface contacts
    rotation_vector: Vector3 | None = None
    rpy: Vector3 | None = None


class ContactSpec(Strict):
    """A frame held where it touches the world: hard equality rows."""

    name: str | None = None  # default: the frame's name
    frame: str  # a frame name or a registry role (left_foot, ...)
    type: Literal["surface", "point"] = "surface"  # 6 rows (pose) or 3 (position)
    # support points in the frame's axes (m); default: the registry's, else a point
    # contact's origin or a surface contact's collision-box footprint
    points: Annotated[list[Vector3], Field(min_length=1)] | None = None
    phases: Annotated[list[PhaseSpec], Field(min_length=1)] | None = None  # default: always


class SupportPolygonSpec(Strict):
    """The CoM's horizontal projection kept inside the active contacts' support polygon."""

    margin: NonNegative = 0.01  # m the polygon is shrunk by
    gain: Positive = 10.0  # 1/s: the CoM closes on an edge at most this times its gap
    contacts: list[str] | None = None  # contact names; default: every contact


class StackConfig(Strict):
    robot: Union[Annotated[str, _robot_name(True)], RobotSpec]
    initial: InitialSpec = InitialSpec()
    dt: Seconds = 0.005  # s (at most MAX_TICKS ticks: see clock_problem)
    duration: Seconds = 2.0  # s
    tasks: Annotated[list[TaskSpec], Field(min_length=1)]
    constraints: ConstraintsSpec = ConstraintsSpec()
    collisions: CollisionsSpec | None = None  # none: no collision avoidance
    contacts: list[ContactSpec] = []
    support_polygon: SupportPolygonSpec | None = None  # none: the CoM is not kept over it
    solver: SolverSpec = SolverSpec()
    joint_interpolation: JointInterpolationSpec | None = None
