"""Collision tick scenarios (configs/talos_self_collision.yaml, configs/panda_obstacle.yaml) as
plain data shared by wbik's and Pink's sides, plus the independent distance check.

Weights are wbik weights (w); Pink takes a cost c = sqrt(w). Only numpy, Pinocchio and Coal
are needed here (no wbik, no Pink).

The independent check (``PairChecker``) builds its own hull geometry model from
example-robot-data with the pairs it is given (by geometry name) and runs
``pin.computeDistances`` on it after each tick, outside the timed region.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

WARMUP_TICKS = 50

SAFETY_DISTANCE = 0.01  # m (d_s)
INFLUENCE_DISTANCE = 0.05  # m (d_i)
COLLISION_GAIN = 1.0  # m/s, wbik's damper: d_dot >= -gain (d - d_s) / (d_i - d_s)
# Pink's barrier is d_dot >= -gain_pink (d - d_min): the same slope near d_s is
# gain_pink = gain / (d_i - d_s) = 25 / s.
PINK_BARRIER_GAIN = COLLISION_GAIN / (INFLUENCE_DISTANCE - SAFETY_DISTANCE)


@dataclass(frozen=True)
class Hand:
    frame: str
    offset: tuple[float, float, float]  # target = start + offset (world axes)
    duration: float  # s to reach it (min-jerk); 0: a step target from tick 0
    position_weight: float = 1.0
    orientation_weight: float = 0.0
    gain: float = 1.0


@dataclass(frozen=True)
class CollisionScenario:
    name: str
    robot: str
    dt: float
    ticks: int  # timed ticks per round (after WARMUP_TICKS)
    hands: tuple[Hand, ...]
    feet: tuple[str, ...] = ()
    foot_weight: float = 1e4
    com_weight: float = 0.0  # 0: no CoM task
    posture_weight: float = 1e-4
    locked_joints: tuple[str, ...] = ()
    self_collision: bool = True
    obstacles: tuple[dict, ...] = field(default_factory=tuple)


SCENARIOS = {
    "talos_self": CollisionScenario(
        "talos_self", "talos", dt=0.01, ticks=300,
        hands=(Hand("gripper_left_base_link", (-0.05, -0.6, 0.05), 2.0),
               Hand("gripper_right_base_link", (-0.05, 0.6, 0.0), 2.0)),
        feet=("left_sole_link", "right_sole_link"), com_weight=10.0),
    "panda_obstacles": CollisionScenario(
        "panda_obstacles", "panda", dt=0.005, ticks=400,
        hands=(Hand("panda_hand", (0.25, 0.0, 0.0), 0.0, 1.0, 0.1, 0.2),),
        locked_joints=("panda_finger_joint1", "panda_finger_joint2"),
        obstacles=(
            {"name": "wall", "type": "box", "size": (0.04, 0.6, 0.6),
             "position": (0.52, 0.0, 0.55)},
            {"name": "table", "type": "plane", "position": (0.0, 0.0, 0.0),
             "normal": (0.0, 0.0, 1.0)},
            {"name": "post", "type": "cylinder", "radius": 0.03, "length": 0.8,
             "position": (0.0, 0.45, 0.4)},
        )),
}


def min_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def hand_target(p0: np.ndarray, hand: Hand, t: float) -> np.ndarray:
    """The hand's target position at time t (world)."""
    s = 1.0 if hand.duration <= 0 else min_jerk(t / hand.duration)
    return p0 + s * np.asarray(hand.offset)


# ---- geometry (own code: hulls, obstacle shapes) -------------------------------------------
def hull_geometry(geometry: pin.GeometryModel) -> pin.GeometryModel:
    """A copy of `geometry` with every mesh replaced by its convex hull and no pair."""
    out = geometry.clone()
    out.removeAllCollisionPairs()
    for obj in out.geometryObjects:
        if isinstance(obj.geometry, coal.BVHModelBase):
            try:
                obj.geometry.buildConvexHull(True, "Qt")
                obj.geometry = obj.geometry.convex
            except (RuntimeError, ValueError):
                pass  # a degenerate mesh stays a mesh
    return out


def obstacle_shape(spec: dict):
    kind = spec["type"]
    if kind == "box":
        return coal.Box(*spec["size"])
    if kind == "cylinder":
        return coal.Cylinder(spec["radius"], spec["length"])
    if kind == "sphere":
        return coal.Sphere(spec["radius"])
    if kind == "plane":  # the solid half-space n . x <= 0 (obstacle axes = world axes here)
        n = np.asarray(spec.get("normal", (0.0, 0.0, 1.0)), dtype=float)
        return coal.Halfspace(n / np.linalg.norm(n), 0.0)
    raise ValueError(f"obstacle type {kind!r} not handled here")


def add_obstacles(geometry: pin.GeometryModel, obstacles) -> list[int]:
    """Add world-fixed obstacles named ``obstacle:<name>`` (wbik's naming); their indices."""
    out = []
    for spec in obstacles:
        pose = pin.SE3(np.eye(3), np.asarray(spec["position"], dtype=float))
        out.append(geometry.addGeometryObject(
            pin.GeometryObject(f"obstacle:{spec['name']}", 0, 0, pose, obstacle_shape(spec))))
    return out


def add_pairs_by_name(geometry: pin.GeometryModel, pair_names) -> None:
    """Add the pairs ``a/b`` (geometry names) to `geometry`, in the given order."""
    index = {g.name: i for i, g in enumerate(geometry.geometryObjects)}
    for name in pair_names:
        a, b = name.split("/")
        geometry.addCollisionPair(pin.CollisionPair(index[a], index[b]))


def load_model(scenario: CollisionScenario):
    """(model, hull geometry with the obstacles, q0) from example-robot-data, locked joints
    removed, free-flyer position limits cleared."""
    import example_robot_data

    robot = example_robot_data.load(scenario.robot)
    model, geometry, q = robot.model, robot.collision_model, robot.q0.copy()
    if scenario.locked_joints:
        locked = [model.getJointId(n) for n in scenario.locked_joints]
        full = model
        model, geometry = pin.buildReducedModel(full, geometry, locked, q)
        keep = [j for j in range(1, full.njoints) if j not in locked]
        q = np.concatenate([q[full.idx_qs[j]:full.idx_qs[j] + full.nqs[j]] for j in keep])
    if model.njoints > 1 and model.joints[1].shortname() == "JointModelFreeFlyer":
        model.lowerPositionLimit[:7] = -np.inf
        model.upperPositionLimit[:7] = np.inf
    geometry = hull_geometry(geometry)
    add_obstacles(geometry, scenario.obstacles)
    return model, geometry, q


class PairChecker:
    """Minimum signed distance over the given pairs, by pin.computeDistances on hulls."""

    def __init__(self, scenario: CollisionScenario, pair_names):
        self.model, self.geometry, _ = load_model(scenario)
        add_pairs_by_name(self.geometry, pair_names)
        self.data = self.model.createData()
        self.gdata = pin.GeometryData(self.geometry)
        self.names = list(pair_names)

    def min_distance(self, q: np.ndarray) -> tuple[float, str]:
        pin.computeDistances(self.model, self.data, self.geometry, self.gdata, q)
        d = np.array([r.min_distance for r in self.gdata.distanceResults])
        k = int(np.argmin(d))
        return float(d[k]), self.names[k]
