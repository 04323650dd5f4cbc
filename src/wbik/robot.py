"""Robot: the immutable model (Pinocchio model, geometry, limits, named frames and postures).

A robot comes from a registry entry (a YAML file in the top-level ``robots/`` folder), from any
example-robot-data name, or from a URDF path (plus optional SRDF, package dirs, floating base).
A fixed-base robot can be given a mobile base (a planar root joint: x, y, yaw). Joints can be
locked at a posture (Pinocchio's reduced model) to work on a sub-chain.
"""

from __future__ import annotations

import fnmatch
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import yaml

from .errors import UnknownNameError, WbikError, shorten
from .resources import data_dir

_PLAIN_NAME = re.compile(r"[A-Za-z0-9_.+-]+")  # registry and example-robot-data names
# Values at or beyond this are "no limit" (URDFs and example-robot-data use 1e308 or inf).
_NO_LIMIT = 1e30
# Where several frames share a name, the one a name lookup means: the body frame first.
_FRAME_PREFERENCE = {pin.FrameType.BODY: 0, pin.FrameType.FIXED_JOINT: 1,
                     pin.FrameType.JOINT: 2, pin.FrameType.OP_FRAME: 3,
                     pin.FrameType.SENSOR: 4}
# (name, index) attribute pairs of the frames a task or constraint reads
_FRAME_ATTRIBUTES = (("frame", "frame_id"), ("reference", "reference_id"),
                     ("other", "other_id"))
# The planar root joint that ``mobile_base`` prepends, and its default velocity limits
# (vx, vy in m/s, wz in rad/s; in the base's own axes).
MOBILE_BASE = "mobile_base"
MOBILE_BASE_MAX_VELOCITY = (0.5, 0.5, 1.0)


def as_index(idx: np.ndarray):
    """A slice when the indices are a contiguous range (a cheap view), else the index array."""
    idx = np.asarray(idx, dtype=int)
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


@dataclass(frozen=True, eq=False)
class Robot:
    """A kinematic model with its limits, useful frames and named postures.

    Joint position limits are kept only for one-dof joints (revolute, prismatic) whose limits
    are finite: a floating base, a mobile base, a continuous joint or a spherical joint has
    none (the free-flyer "limits" that example-robot-data writes are not physical and are
    dropped).

    A mobile base (``mobile_base``) is the planar root joint named ``mobile_base`` (q: x, y,
    cos yaw, sin yaw; v: vx, vy, wz in the base's own axes) with velocity limits; a floating
    base is a free flyer without any. ``base_v`` is the base's velocity slice either way.
    """

    name: str
    model: pin.Model
    visual_model: pin.GeometryModel | None
    collision_model: pin.GeometryModel | None
    postures: dict[str, np.ndarray]
    default_posture: str
    frames: dict[str, str] = field(default_factory=dict)  # role (end_effector, ...) -> frame
    floating_base: bool = False
    source: str = ""
    srdf: str | None = None  # path of the SRDF whose disabled pairs were removed, if any
    # self-collision filters: (pattern_a, pattern_b) link-or-geometry names (fnmatch globs)
    collision_include: tuple = ()
    collision_exclude: tuple = ()
    mobile_base: bool = False  # the root joint is the planar ``mobile_base``
    # frame name -> support points (k x 3, in the frame's axes) of a contact there
    contact_points: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self):
        m = self.model
        if m.nv == 0:  # (nothing to solve for, and Pinocchio's kinematics crash on nv = 0)
            raise WbikError(f"robot {self.name!r} has no degree of freedom: every joint is "
                            "fixed or locked, so there is nothing to move")
        if self.floating_base and not _free_flyer_root(m):
            raise WbikError(f"robot {self.name!r}: floating_base needs a free-flyer root "
                            f"joint, its first joint is {m.joints[1].shortname()}")
        lim_v, lim_q, turn_q = [], [], []
        for j in range(1, m.njoints):
            if m.nqs[j] == 2 and m.nvs[j] == 1:  # continuous: (cos, sin)
                turn_q.append(m.idx_qs[j])
            if m.nqs[j] == 1 and m.nvs[j] == 1:
                lo, hi = m.lowerPositionLimit[m.idx_qs[j]], m.upperPositionLimit[m.idx_qs[j]]
                if -_NO_LIMIT < lo < hi < _NO_LIMIT:
                    lim_v.append(m.idx_vs[j])
                    lim_q.append(m.idx_qs[j])
        vel = np.array(m.velocityLimit, dtype=float)
        vel[(vel <= 0) | (vel >= _NO_LIMIT)] = np.inf  # 0 in a URDF means "not given"
        if self.floating_base:  # the free flyer's (joint 1, velocities 0 to 5)
            vel[:6] = np.inf
        # Frame names: a joint frame and a body frame may share one (a link named like its
        # joint); the name then means the body frame (see ``shared_frame_names``).
        index, shared = {}, {}
        for i, f in enumerate(m.frames):
            if f.name in index:
                shared.setdefault(f.name, [m.frames[index[f.name]].type]).append(f.type)
                if _FRAME_PREFERENCE.get(f.type, 9) >= \
                        _FRAME_PREFERENCE.get(m.frames[index[f.name]].type, 9):
                    continue
            index[f.name] = i
        object.__setattr__(self, "_frame_index", index)
        # name -> the kinds of frame that share it, the one it means first ("body", ...)
        object.__setattr__(self, "shared_frame_names", {
            name: [_frame_kind(t) for t in sorted(types, key=lambda t: (
                t != m.frames[index[name]].type, _FRAME_PREFERENCE.get(t, 9)))]
            for name, types in shared.items()})
        object.__setattr__(self, "limited_v", np.array(lim_v, dtype=int))
        object.__setattr__(self, "limited_q", np.array(lim_q, dtype=int))
        object.__setattr__(self, "continuous_q", np.array(turn_q, dtype=int))  # cos indices
        # the same as slices where contiguous: cheap views on the per-tick path
        object.__setattr__(self, "limited_v_index", as_index(lim_v))
        object.__setattr__(self, "limited_q_index", as_index(lim_q))
        object.__setattr__(self, "lower", np.array(m.lowerPositionLimit)[lim_q])
        object.__setattr__(self, "upper", np.array(m.upperPositionLimit)[lim_q])
        object.__setattr__(self, "velocity_limit", vel)
        # the base's velocity coordinates: 6 of a free flyer, 3 of a mobile base, else none
        nb = 6 if self.floating_base else 3 if self.mobile_base else 0
        object.__setattr__(self, "base_v", slice(0, nb))

    # ---- sizes and names -------------------------------------------------------------------
    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def q0(self) -> np.ndarray:
        """The default posture (a copy)."""
        return self.postures[self.default_posture].copy()

    @property
    def joint_names(self) -> list[str]:
        return list(self.model.names)[1:]

    @property
    def frame_names(self) -> list[str]:
        return [f.name for f in self.model.frames]

    def frame_id(self, name: str) -> int:
        """Index of a frame given by its name or by a registry role such as ``end_effector``.

        Where several frames share the name (a joint and a body frame, say: a link named like
        its joint), the body frame's (``shared_frame_names`` lists such names)."""
        name = self.frames.get(name, name)
        fid = self._frame_index.get(name) if isinstance(name, str) else None
        if fid is None:
            raise UnknownNameError("frame", name, [*self.frame_names, *self.frames],
                                   f" of robot {self.name!r}")
        return fid

    def same_model(self, other: Robot) -> bool:
        """Whether ``other`` is this robot or one loaded alike (the same joints and frames):
        tasks and constraints built on one work on the other's configurations."""
        if other is self or other.model is self.model:
            return True
        a, b = self.model, other.model
        return (a.nq == b.nq and a.nv == b.nv and list(a.names) == list(b.names)
                and self.frame_names == other.frame_names)

    def check_built_on(self, items, what: str = "") -> None:
        """A WbikError unless every task or constraint in ``items`` was built on this robot
        (or on one loaded alike): a task built on another robot would read another frame."""
        for item in items:
            label = f"{type(item).__name__} {getattr(item, 'name', '')!r}".replace(" ''", "")
            for owner in (getattr(item, "robot", None),
                          getattr(getattr(item, "scene", None), "robot", None),
                          *(getattr(c, "robot", None) for c in getattr(item, "contacts", ()))):
                if isinstance(owner, Robot) and not self.same_model(owner):
                    raise WbikError(f"{label} was built on robot {owner.name!r} (nq "
                                    f"{owner.nq}, nv {owner.nv}), not on {self.name!r} (nq "
                                    f"{self.nq}, nv {self.nv}){what}: build it on the robot "
                                    "it is solved with")
            model = getattr(item, "model", None)
            if isinstance(model, pin.Model) and model is not self.model and not (
                    model.nq == self.nq and model.nv == self.nv
                    and list(model.names) == list(self.model.names)):
                raise WbikError(f"{label} was built on another robot (nq {model.nq}, nv "
                                f"{model.nv}) than {self.name!r} (nq {self.nq}, nv "
                                f"{self.nv}){what}: build it on the robot it is solved with")
            for key, key_id in _FRAME_ATTRIBUTES:
                frame, held = getattr(item, key, None), getattr(item, key_id, None)
                if not isinstance(frame, str) or held is None:
                    continue
                name = self.frames.get(frame, frame)
                fid = self._frame_index.get(name)
                if fid != held:
                    here = (f"is frame {held} there but frame {fid} of {self.name!r}"
                            if fid is not None else
                            f"(frame {held} there) is not a frame of {self.name!r}")
                    raise WbikError(f"{label} was built on another robot than {self.name!r}"
                                    f"{what}: its {key} {frame!r} {here}; build it on the robot "
                                    "it is solved with")

    def joint_id(self, name: str) -> int:
        if not self.model.existJointName(name):
            raise UnknownNameError("joint", name, self.joint_names,
                                   f" of robot {self.name!r}")
        return self.model.getJointId(name)

    def posture(self, name: str) -> np.ndarray:
        if name not in self.postures:
            raise UnknownNameError("posture", name, self.postures,
                                   f" of robot {self.name!r}")
        return self.postures[name].copy()

    def velocity_indices(self, joints: list[str] | tuple[str, ...] | str,
                         what: str = "joints") -> np.ndarray:
        """The velocity coordinates (sorted) of the joints named by ``joints`` (names or
        globs such as ``"arm_*"``); every pattern must match a joint."""
        if isinstance(joints, str):
            joints = [joints]
        m, names, idx = self.model, self.joint_names, set()
        for pattern in joints:
            matches = fnmatch.filter(names, pattern)
            if not matches:
                raise UnknownNameError("joint", pattern, names, f" of robot {self.name!r} ({what})")
            for name in matches:
                j = m.getJointId(name)
                idx.update(range(m.idx_vs[j], m.idx_vs[j] + m.nvs[j]))
        return np.array(sorted(idx), dtype=int)

    def set_joints(self, q: np.ndarray, values: dict[str, float]) -> np.ndarray:
        """A copy of q with the given one-dof joints set (radians or metres)."""
        return _set_by_name(self.model, q, values, self.name)

    def random_configuration(self, rng: np.random.Generator,
                             base: np.ndarray | None = None) -> np.ndarray:
        """Limited joints uniform inside their limits, continuous joints at a uniform angle;
        every other coordinate (a floating or mobile base, say) taken from ``base`` (default
        q0)."""
        q = self.q0 if base is None else np.array(base, dtype=float)
        # (lower + width * U[0, 1): the same law as rng.uniform(lower, upper), 6x cheaper)
        q[self.limited_q] = self.lower + (self.upper - self.lower) * rng.random(len(self.lower))
        if len(self.continuous_q):
            angle = np.pi * (2 * rng.random(len(self.continuous_q)) - 1)
            q[self.continuous_q], q[self.continuous_q + 1] = np.cos(angle), np.sin(angle)
        return q

    def limit_violation(self, q: np.ndarray) -> float:
        """How far (rad or m) q is past any position limit; 0 inside them."""
        if not len(self.limited_q):
            return 0.0
        qi = q[self.limited_q]
        return float(max(0.0, np.max(self.lower - qi), np.max(qi - self.upper)))


# ---- loading ---------------------------------------------------------------------------------
def registry_names() -> list[str]:
    return sorted(p.stem for p in data_dir("robots").glob("*.yaml"))


def example_robot_data_names() -> list[str]:
    from example_robot_data.robots_loader import ROBOTS

    return sorted(ROBOTS)


def load_robot(spec: str | dict | Path, **overrides: Any) -> Robot:
    """Load a robot.

    ``spec`` is a registry name (``robots/<name>.yaml``), an example-robot-data name, a path to
    a ``.urdf`` file, or a dict ``{urdf, package_dirs, srdf, floating_base}`` or
    ``{name, locked_joints, ...}``. Keyword overrides (``locked_joints``, ``floating_base``,
    ``mobile_base``, ``package_dirs``, ``srdf``, ``collision_include``,
    ``collision_exclude``) are merged into the spec; each replaces the registry entry's value.

    ``mobile_base``: ``True`` or ``{"max_velocity": [vx, vy, wz]}`` (m/s, m/s, rad/s, in the
    base's own axes; one number for all three; default ``MOBILE_BASE_MAX_VELOCITY``) puts a
    fixed-base robot on a planar base: a ``JointModelPlanar`` root joint named
    ``mobile_base`` (nq 4: x, y, cos yaw, sin yaw; nv 3) carrying the whole robot, its visual
    and collision geometry (collision pairs kept). Every posture gets the base at
    x = y = yaw = 0. ``locked_joints`` may lock ``mobile_base`` itself (the robot is then
    fixed again). A robot with a floating base cannot have one.

    ``srdf`` with an example-robot-data robot replaces that robot's SRDF for the collision
    pairs (a file written by ``wbik srdf``, say). ``collision_include`` /
    ``collision_exclude`` (registry: ``collisions: {include: [[a, b], ...], exclude: ...}``)
    are pairs of link-or-geometry name patterns for ``wbik.collision.select_pairs``.
    """
    if isinstance(spec, Path):
        spec = {"urdf": str(spec)}
    elif isinstance(spec, str):
        spec = {"urdf": spec} if spec.endswith(".urdf") else {"name": spec}
    spec = {**spec, **{k: v for k, v in overrides.items() if v is not None}}
    name = spec.get("name")
    entry: dict[str, Any] = {}
    if name is not None:
        if not isinstance(name, str) or not _PLAIN_NAME.fullmatch(name) or ".." in name:
            # a name is looked up as robots/<name>.yaml: a path would read any YAML file
            raise WbikError(f"robot name {shorten(name)} is not a plain name (letters, digits "
                            "and _ - . +; a URDF is given by a path ending in .urdf)")
        path = data_dir("robots") / f"{name}.yaml"
        if path.is_file():
            entry = yaml.safe_load(path.read_text()) or {}
            spec = {**entry.get("source", {}), **{k: v for k, v in spec.items() if k != "name"}}
        elif name in example_robot_data_names():
            spec = {"example_robot_data": name, **{k: v for k, v in spec.items() if k != "name"}}
        else:
            raise UnknownNameError("robot", name, [*registry_names(), *example_robot_data_names()])
    locked = spec.get("locked_joints", entry.get("locked_joints", [])) or []
    include, exclude = _collision_filters(entry, spec, name)
    mobile = _mobile_base_velocity(spec.get("mobile_base"))
    if mobile is not None and spec.get("floating_base"):
        raise WbikError("floating_base and mobile_base exclude each other: a mobile base is a "
                        "planar root joint for a fixed-base robot")

    if "example_robot_data" in spec:
        model, visual, collision, postures, floating, source, srdf = _from_example_robot_data(
            spec["example_robot_data"], spec.get("srdf"))
    elif "urdf" in spec:
        model, visual, collision, postures, floating, source, srdf = _from_urdf(spec)
    else:
        raise WbikError(f"robot spec {spec!r} names neither a registry entry, "
                        "an example-robot-data robot nor a URDF")
    name = name or Path(source).stem
    if mobile is not None:
        if floating:
            raise WbikError(f"robot {name!r} has a floating base (a free-flyer root joint): "
                            "mobile_base puts a fixed-base robot on a planar base")
        model, visual, collision, postures = _add_mobile_base(model, visual, collision,
                                                              postures, mobile, name)

    # Registry postures are joint overrides on the source's default posture.
    base = postures.get(entry.get("base_posture", ""), next(iter(postures.values())))
    for pname, joints in (entry.get("postures") or {}).items():
        postures[pname] = _set_by_name(model, base, joints or {}, name)
    default = entry.get("default_posture", next(iter(postures)))

    if model.nv == 0:
        raise WbikError(f"robot {name!r} ({source}) has no movable joint (only fixed ones, or "
                        "none): there is nothing to solve for")
    if locked:
        model, visual, collision, postures = _lock_joints(
            model, visual, collision, postures, postures[default], locked, name)
        # locking root_joint fixes the base where the default posture puts it
        floating = floating and _free_flyer_root(model)
    frames = dict(entry.get("frames") or {})
    mobile = mobile is not None and model.existJointName(MOBILE_BASE)  # not locked
    robot = Robot(name, model, visual, collision, postures, default, frames, floating, source,
                  srdf, include, exclude, mobile, _contact_points(entry, frames, model, name))
    for role in frames:
        robot.frame_id(role)  # a registry entry naming a missing frame is a bug: fail early
    if include or exclude:  # so are collision patterns naming no link and no geometry
        from .collision.pairs import check_patterns

        check_patterns(robot)
    return robot


def _frame_kind(frame_type) -> str:
    """"body", "joint", "fixed joint", "op frame" or "sensor"."""
    return frame_type.name.lower().replace("_", " ")


def _free_flyer_root(model: pin.Model) -> bool:
    """Whether the model's first joint is a free flyer (a floating base)."""
    return model.njoints > 1 and model.joints[1].shortname() == "JointModelFreeFlyer"


def _contact_points(entry: dict, frames: dict, model: pin.Model, robot: str) -> dict:
    """The registry's ``contact_points``: frame or role -> [[x, y, z], ...] (m, the frame's
    axes), keyed by frame name."""
    out = {}
    for key, points in (entry.get("contact_points") or {}).items():
        frame = frames.get(key, key)
        P = np.array(points, dtype=float)
        if not model.existFrame(frame) or P.ndim != 2 or P.shape[1] != 3 or not len(P) \
                or not np.all(np.isfinite(P)):
            raise WbikError(f"robots/{robot}.yaml: contact_points.{key} must name a frame and "
                            "give a list of [x, y, z] points (m, in its axes)")
        out[frame] = P
    return out


def collision_patterns(value: Any, where: str) -> tuple[tuple[str, str], ...]:
    """Validate a list of (pattern_a, pattern_b) name pairs; a tuple of string pairs."""
    if value is None:
        return ()
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
        raise WbikError(f"{where} must be a list of [link_a, link_b] pairs, got {value!r}")
    out = []
    for k, item in enumerate(value):
        if (not isinstance(item, (list, tuple)) or len(item) != 2
                or not all(isinstance(x, str) and x for x in item)):
            raise WbikError(f"{where}[{k}] must be a pair of two link or geometry names "
                            f"(globs allowed), e.g. [arm_left_7_link, 'leg_left_*'], "
                            f"got {item!r}")
        out.append((item[0], item[1]))
    return tuple(out)


def _mobile_base_velocity(value: Any) -> np.ndarray | None:
    """The mobile base's velocity limits (vx, vy, wz) a ``mobile_base`` value asks for, or
    None without one (None or False)."""
    if value is None or value is False:
        return None
    if value is True:
        value = {}
    if not isinstance(value, dict) or set(value) - {"max_velocity"}:
        raise WbikError(f"mobile_base must be true, false or a mapping with the key "
                        f"max_velocity, got {value!r}")
    given = value.get("max_velocity", MOBILE_BASE_MAX_VELOCITY)
    try:
        v = np.array(given, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        v = np.zeros(0)
    if v.size == 1:
        v = np.full(3, v[0])
    if (v.size != 3 or isinstance(given, (bool, str)) or not np.all(np.isfinite(v))
            or np.any(v <= 0)):
        raise WbikError("mobile_base.max_velocity must be one number or three [vx, vy, wz] "
                        f"(m/s, m/s, rad/s), finite and > 0, got {given!r}")
    return v


def _add_mobile_base(model, visual, collision, postures, max_velocity, robot):
    """The model, geometry and postures on a planar root joint ``mobile_base``."""
    if model.existJointName(MOBILE_BASE) or model.existFrame(MOBILE_BASE):
        raise WbikError(f"robot {robot!r} already has a joint or frame named {MOBILE_BASE!r}")
    base = pin.Model()
    base.name = model.name
    joint = base.addJoint(0, pin.JointModelPlanar(), pin.SE3.Identity(), MOBILE_BASE)
    frame = base.addJointFrame(joint)
    out, geoms = None, []
    for geom in (visual, collision):
        if geom is None:
            geoms.append(None)
            continue
        # appendModel keeps geomModelB's collision pairs (re-indexed)
        out, appended = pin.appendModel(base, model, pin.GeometryModel(), geom, frame,
                                        pin.SE3.Identity())
        geoms.append(appended)
    if out is None:
        out = pin.appendModel(base, model, frame, pin.SE3.Identity())
    for limit in ("velocityLimit", "lowerVelocityLimit"):  # Pinocchio: both magnitudes
        if hasattr(out, limit):
            v = np.array(getattr(out, limit), dtype=float)
            v[:3] = max_velocity
            setattr(out, limit, v)
    at_origin = np.array([0.0, 0.0, 1.0, 0.0])  # x, y, cos yaw, sin yaw
    postures = {k: np.concatenate([at_origin, q]) for k, q in postures.items()}
    return out, geoms[0], geoms[1], postures


def _collision_filters(entry: dict, spec: dict, name: str | None):
    block = entry.get("collisions") or {}
    where = f"robots/{name}.yaml: collisions" if entry else "collisions"
    if not isinstance(block, dict) or set(block) - {"include", "exclude"}:
        raise WbikError(f"{where} must be a mapping with the keys include and exclude, "
                        f"got {block!r}")
    include = spec.get("collision_include", block.get("include"))
    exclude = spec.get("collision_exclude", block.get("exclude"))
    return (collision_patterns(include, "collision_include" if "collision_include" in spec
                               else f"{where}.include"),
            collision_patterns(exclude, "collision_exclude" if "collision_exclude" in spec
                               else f"{where}.exclude"))


def _from_example_robot_data(name: str, srdf_override: str | None = None):
    from example_robot_data.robots_loader import ROBOTS, loader

    if name not in ROBOTS:
        raise UnknownNameError("example-robot-data robot", name, ROBOTS)
    sdf = getattr(ROBOTS[name], "sdf_filename", "")
    if sdf and not getattr(pin, "WITH_SDFORMAT", False):
        # (example-robot-data's own message asks for "pinocchio >= 3.0.0", whatever the
        # version: it means a Pinocchio built with SDFormat)
        raise WbikError(f"example-robot-data robot {name!r} is an SDF model ({sdf}), and this "
                        f"Pinocchio ({pin.__version__}) is built without SDF support "
                        "(pinocchio.WITH_SDFORMAT is false): it cannot be loaded")
    try:
        robot_loader = loader(name)
    except (ImportError, AttributeError, OSError, RuntimeError, ValueError) as exc:
        raise WbikError(f"example-robot-data cannot load robot {name!r}: "
                        f"{type(exc).__name__}: {exc}") from exc
    wrapper = robot_loader.robot
    if len(getattr(wrapper, "constraint_models", None) or ()):
        raise WbikError(f"example-robot-data robot {name!r} has closed kinematic loops "
                        f"({len(wrapper.constraint_models)} loop constraints): wbik solves "
                        "kinematic trees only, and would pull the loops apart")
    model = wrapper.model
    # the loader already removed its SRDF's disabled pairs from the collision model
    srdf = getattr(robot_loader, "srdf_path", None)
    srdf = str(Path(srdf).resolve()) if srdf and Path(srdf).is_file() else None
    if srdf_override:
        srdf = _srdf_path(srdf_override)
        _apply_srdf(model, wrapper.collision_model, srdf)
    floating = _free_flyer_root(model)
    postures = {"default": np.array(wrapper.q0, dtype=float)}
    postures.update(_reference_postures(model))
    postures["neutral"] = pin.neutral(model)
    return (model, wrapper.visual_model, _on_model(model, wrapper.collision_model), postures,
            floating, name, srdf)


def _on_model(model: pin.Model, geometry: pin.GeometryModel | None):
    """The geometry without its objects on joints or frames the model does not have: a loader
    that cuts a robot down (example-robot-data's talos_legs keeps the legs' joints only)
    filters its visual model but leaves the whole robot's collision model. Its collision
    pairs are not kept (wbik selects its own)."""
    if geometry is None:
        return None
    objects = [g for g in geometry.geometryObjects
               if g.parentJoint < model.njoints and g.parentFrame < model.nframes]
    if len(objects) == geometry.ngeoms:
        return geometry
    kept = pin.GeometryModel()
    for g in objects:
        kept.addGeometryObject(g)
    return kept


def _from_urdf(spec: dict):
    urdf = Path(spec["urdf"])
    if not urdf.is_absolute() and not urdf.exists():
        urdf = data_dir("robots") / urdf  # registry entries name URDFs next to them
    if not urdf.is_file():
        raise WbikError(f"URDF file not found: {spec['urdf']}")
    dirs = [str(Path(d)) for d in spec.get("package_dirs", [])] or [str(urdf.parent)]
    floating = bool(spec.get("floating_base", False))
    root = pin.JointModelFreeFlyer() if floating else None
    try:
        if root is None:
            model = pin.buildModelFromUrdf(str(urdf))
        else:
            model = pin.buildModelFromUrdf(str(urdf), root)
        visual = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.VISUAL,
                                       package_dirs=dirs)
        collision = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.COLLISION,
                                          package_dirs=dirs)
    except (RuntimeError, ValueError) as exc:
        raise WbikError(f"cannot load URDF {urdf}: {exc}") from exc
    postures = {"neutral": pin.neutral(model)}
    srdf = None
    if spec.get("srdf"):
        srdf = _srdf_path(spec["srdf"], urdf.parent)
        try:
            pin.loadReferenceConfigurations(model, srdf, False)
        except (RuntimeError, ValueError) as exc:
            raise WbikError(f"cannot read the SRDF {srdf}: {exc}") from exc
        _apply_srdf(model, collision, srdf)
        postures = {**_reference_postures(model), **postures}
    return model, visual, collision, postures, floating, str(urdf), srdf


def _srdf_path(path: str | Path, relative_to: Path | None = None) -> str:
    """The absolute path of an SRDF (relative paths: from the cwd, else from relative_to)."""
    srdf = Path(path)
    if not srdf.is_absolute() and not srdf.exists() and relative_to is not None:
        srdf = relative_to / srdf
    if not srdf.is_file():
        raise WbikError(f"SRDF file not found: {path}")
    return str(srdf.resolve())


def _apply_srdf(model: pin.Model, collision: pin.GeometryModel, srdf: str) -> None:
    """Every pair of geometries (Pinocchio's: not on the same joint) but the SRDF's disabled."""
    collision.removeAllCollisionPairs()
    collision.addAllCollisionPairs()
    try:
        pin.removeCollisionPairs(model, collision, srdf, False)
    except (RuntimeError, ValueError) as exc:
        raise WbikError(f"cannot read the SRDF {srdf}: {exc}") from exc


def _reference_postures(model: pin.Model) -> dict[str, np.ndarray]:
    return {e.key(): np.array(e.data(), dtype=float) for e in model.referenceConfigurations}


def _set_by_name(model: pin.Model, q: np.ndarray, joints: dict, robot: str) -> np.ndarray:
    q = np.array(q, dtype=float)
    for joint, value in joints.items():
        if not model.existJointName(joint):
            raise UnknownNameError("joint", joint, list(model.names)[1:],
                                   f" of robot {robot!r}")
        j = model.getJointId(joint)
        if model.nqs[j] != 1:
            raise WbikError(f"joint {joint!r} has {model.nqs[j]} coordinates; "
                            "only one-dof joints can be set by value")
        q[model.idx_qs[j]] = float(value)
    return q


def _lock_joints(model, visual, collision, postures, q_ref, locked, robot):
    names = list(model.names)[1:]
    ids = []
    for pattern in locked:  # a joint name or a glob such as "hand_*"
        matches = fnmatch.filter(names, pattern)
        if not matches:
            raise UnknownNameError("joint", pattern, names,
                                   f" of robot {robot!r} (locked_joints)")
        ids += [model.getJointId(j) for j in matches if model.getJointId(j) not in ids]
    geoms = [g for g in (visual, collision) if g is not None]
    if all(j in ids for j in range(1, model.njoints)):
        raise WbikError(f"robot {robot!r}: locked_joints {list(locked)} lock every joint, so "
                        "no degree of freedom is left to solve for; leave at least one free")
    reduced, reduced_geoms = pin.buildReducedModel(model, geoms, ids, q_ref)
    it = iter(reduced_geoms)
    visual = next(it) if visual is not None else None
    collision = next(it) if collision is not None else None
    # Keep each posture's values of the joints that remain.
    reduced_postures = {}
    for pname, q in postures.items():
        qr = pin.neutral(reduced)
        for j in range(1, reduced.njoints):
            jf = model.getJointId(reduced.names[j])
            qr[reduced.idx_qs[j]:reduced.idx_qs[j] + reduced.nqs[j]] = \
                q[model.idx_qs[jf]:model.idx_qs[jf] + model.nqs[jf]]
        reduced_postures[pname] = qr
    return reduced, visual, collision, reduced_postures
