"""Robot: the immutable model (Pinocchio model, geometry, limits, named frames and postures).

A robot comes from a registry entry (a YAML file in the top-level ``robots/`` folder), from any
example-robot-data name, or from a URDF path (plus optional SRDF, package dirs, floating base).
Joints can be locked at a posture (Pinocchio's reduced model) to work on a sub-chain.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import yaml

from .errors import UnknownNameError, WbikError
from .resources import data_dir

# Values at or beyond this are "no limit" (URDFs and example-robot-data use 1e308 or inf).
_NO_LIMIT = 1e30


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
    are finite: a floating base, a continuous joint or a spherical joint has none (the
    free-flyer "limits" that example-robot-data writes are not physical and are dropped).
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

    def __post_init__(self):
        m = self.model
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
        if self.floating_base:
            vel[:6] = np.inf
        object.__setattr__(self, "limited_v", np.array(lim_v, dtype=int))
        object.__setattr__(self, "limited_q", np.array(lim_q, dtype=int))
        object.__setattr__(self, "continuous_q", np.array(turn_q, dtype=int))  # cos indices
        # the same as slices where contiguous: cheap views on the per-tick path
        object.__setattr__(self, "limited_v_index", as_index(lim_v))
        object.__setattr__(self, "limited_q_index", as_index(lim_q))
        object.__setattr__(self, "lower", np.array(m.lowerPositionLimit)[lim_q])
        object.__setattr__(self, "upper", np.array(m.upperPositionLimit)[lim_q])
        object.__setattr__(self, "velocity_limit", vel)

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
        """Index of a frame given by its name or by a registry role such as ``end_effector``."""
        name = self.frames.get(name, name)
        if not self.model.existFrame(name):
            raise UnknownNameError("frame", name, [*self.frame_names, *self.frames],
                                   f" of robot {self.name!r}")
        return self.model.getFrameId(name)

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

    def set_joints(self, q: np.ndarray, values: dict[str, float]) -> np.ndarray:
        """A copy of q with the given one-dof joints set (radians or metres)."""
        return _set_by_name(self.model, q, values, self.name)

    def random_configuration(self, rng: np.random.Generator,
                             base: np.ndarray | None = None) -> np.ndarray:
        """Limited joints uniform inside their limits, continuous joints at a uniform angle;
        every other coordinate (a floating base, say) taken from ``base`` (default q0)."""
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
    ``package_dirs``, ``srdf``) are merged into the spec.
    """
    if isinstance(spec, Path):
        spec = {"urdf": str(spec)}
    elif isinstance(spec, str):
        spec = {"urdf": spec} if spec.endswith(".urdf") else {"name": spec}
    spec = {**spec, **{k: v for k, v in overrides.items() if v is not None}}
    name = spec.get("name")
    entry: dict[str, Any] = {}
    if name is not None:
        path = data_dir("robots") / f"{name}.yaml"
        if path.is_file():
            entry = yaml.safe_load(path.read_text()) or {}
            spec = {**entry.get("source", {}), **{k: v for k, v in spec.items() if k != "name"}}
        elif name in example_robot_data_names():
            spec = {"example_robot_data": name, **{k: v for k, v in spec.items() if k != "name"}}
        else:
            raise UnknownNameError("robot", name, [*registry_names(), *example_robot_data_names()])
    locked = spec.get("locked_joints", entry.get("locked_joints", [])) or []

    if "example_robot_data" in spec:
        model, visual, collision, postures, floating, source = _from_example_robot_data(
            spec["example_robot_data"])
    elif "urdf" in spec:
        model, visual, collision, postures, floating, source = _from_urdf(spec)
    else:
        raise WbikError(f"robot spec {spec!r} names neither a registry entry, "
                        "an example-robot-data robot nor a URDF")
    name = name or Path(source).stem

    # Registry postures are joint overrides on the source's default posture.
    base = postures.get(entry.get("base_posture", ""), next(iter(postures.values())))
    for pname, joints in (entry.get("postures") or {}).items():
        postures[pname] = _set_by_name(model, base, joints or {}, name)
    default = entry.get("default_posture", next(iter(postures)))

    if locked:
        model, visual, collision, postures = _lock_joints(
            model, visual, collision, postures, postures[default], locked, name)
    frames = dict(entry.get("frames") or {})
    robot = Robot(name, model, visual, collision, postures, default, frames, floating, source)
    for role in frames:
        robot.frame_id(role)  # a registry entry naming a missing frame is a bug: fail early
    return robot


def _from_example_robot_data(name: str):
    from example_robot_data.robots_loader import ROBOTS, loader

    if name not in ROBOTS:
        raise UnknownNameError("example-robot-data robot", name, ROBOTS)
    wrapper = loader(name).robot
    model = wrapper.model
    floating = model.njoints > 1 and model.joints[1].shortname() == "JointModelFreeFlyer"
    postures = {"default": np.array(wrapper.q0, dtype=float)}
    postures.update(_reference_postures(model))
    postures["neutral"] = pin.neutral(model)
    return model, wrapper.visual_model, wrapper.collision_model, postures, floating, name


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
    if spec.get("srdf"):
        srdf = Path(spec["srdf"])
        if not srdf.is_absolute() and not srdf.exists():
            srdf = urdf.parent / srdf
        pin.loadReferenceConfigurations(model, str(srdf), False)
        collision.addAllCollisionPairs()
        pin.removeCollisionPairs(model, collision, str(srdf), False)
        postures = {**_reference_postures(model), **postures}
    return model, visual, collision, postures, floating, str(urdf)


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
