"""The tick scenarios of BENCHMARKS.md, as plain data shared by wbik's and the peers' sides.

Only numpy and Pinocchio are needed here, so the PlaCo side (its own venv, pin 3.8) can import
this file too.  Weights follow Pink's convention: a *cost* c enters the objective squared,
c^2 * ||residual||^2.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

DT = 0.005
WARMUP_TICKS = 50
TIMED_TICKS = 2000
OMEGA = 2.0 * np.pi * 0.5  # rad/s
AMPLITUDE = 0.10  # m

FOOT_COST = 10.0
HAND_COST = 1.0
COM_COST = 1.0
POSTURE_COST = 1e-3


@dataclass(frozen=True)
class Scenario:
    name: str
    robot: str  # example-robot-data name
    moving: tuple[tuple[str, float], ...]  # (frame, sign s)
    fixed: tuple[str, ...] = ()  # feet, held at their start pose
    com: bool = False
    velocity_limits: bool = False
    locked_joints: tuple[str, ...] = ()
    start: dict = field(default_factory=dict)  # joint name -> value, over the robot's q0
    base_identity: bool = False  # floating base placed at the identity
    # the fixed frames as hard surface contacts (equality rows), not weighted frame tasks
    contacts: bool = False
    support_margin: float | None = None  # m: a support polygon over the contacts, shrunk so
    baseline: str | None = None  # the scenario this one is read against (ratio this / it)


SCENARIOS = {
    "ur5": Scenario(
        "ur5",
        "ur5",
        moving=(("tool0", 1.0),),
        start={
            "shoulder_pan_joint": 0.0,
            "shoulder_lift_joint": -1.0,
            "elbow_joint": 1.5,
            "wrist_1_joint": -2.0708,
            "wrist_2_joint": -1.5708,
            "wrist_3_joint": 0.0,
        },
    ),
    "panda": Scenario(
        "panda",
        "panda",
        moving=(("panda_hand", 1.0),),
        velocity_limits=True,
        locked_joints=("panda_finger_joint1", "panda_finger_joint2"),
    ),
    "talos": Scenario(
        "talos",
        "talos",
        moving=(("gripper_left_base_link", 1.0), ("gripper_right_base_link", -1.0)),
        fixed=("left_sole_link", "right_sole_link"),
        com=True,
    ),
    # talos with both soles as hard surface contacts and the CoM's x-y projection kept inside
    # their support polygon (2 cm margin); hands, CoM task and posture as in talos
    "talos_contacts": Scenario(
        "talos_contacts",
        "talos",
        moving=(("gripper_left_base_link", 1.0), ("gripper_right_base_link", -1.0)),
        fixed=("left_sole_link", "right_sole_link"),
        com=True,
        contacts=True,
        support_margin=0.02,
        baseline="talos",
    ),
    "g1": Scenario(
        "g1",
        "g1",
        moving=(("left_rubber_hand", 1.0), ("right_rubber_hand", -1.0)),
        fixed=("left_ankle_roll_link", "right_ankle_roll_link"),
        com=True,
        base_identity=True,
        start={
            **{f"{side}_hip_pitch_joint": -0.3 for side in ("left", "right")},
            **{f"{side}_knee_joint": 0.6 for side in ("left", "right")},
            **{f"{side}_ankle_pitch_joint": -0.3 for side in ("left", "right")},
            **{f"{side}_shoulder_pitch_joint": -0.3 for side in ("left", "right")},
            "left_shoulder_roll_joint": 0.25,
            "right_shoulder_roll_joint": -0.25,
            **{f"{side}_elbow_joint": 0.6 for side in ("left", "right")},
        },
    ),
}


def start_configuration(scenario: Scenario, model, q0: np.ndarray) -> np.ndarray:
    """The scenario's start q on `model` (already reduced if joints are locked)."""
    q = np.array(q0, dtype=float)
    if scenario.base_identity:
        q[:7] = [0, 0, 0, 0, 0, 0, 1]
    for joint, value in scenario.start.items():
        q[model.idx_qs[model.getJointId(joint)]] = value
    return q


def moving_target(p0: np.ndarray, sign: float, t: float) -> np.ndarray:
    """p*(t) = p0 + 0.10 [0, s sin(w t), 1 - cos(w t)] (world frame, metres)."""
    x, y, z = p0.tolist()  # (plain floats: a fifth of the time numpy takes on 3 numbers, so
    # the harness's own cost, the same on every side, stays small beside the solvers')
    return np.array((x, y + AMPLITUDE * sign * math.sin(OMEGA * t),
                     z + AMPLITUDE * (1.0 - math.cos(OMEGA * t))))


def mean_distance(points, targets) -> float:
    """The mean distance (m) between the moving frames' positions and their targets."""
    return sum(float(np.linalg.norm(p - t)) for p, t in zip(points, targets)) / len(targets)


def time_ticks(bench, ticks: int, warmup: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-tick seconds and tracking errors (m) of `ticks` ticks after `warmup` untimed ones,
    the same loop on every side: bench.reset(), then each tick timed (bench.tick(k): move the
    targets, solve, integrate, update the kinematics) and, untimed after it, its tracking
    error (bench.error()) and the bench's check (bench.after_tick(), when it has one)."""
    bench.reset()
    after = getattr(bench, "after_tick", None)
    for k in range(warmup):
        bench.tick(k)
        if after is not None:
            after()
    times, errors = np.empty(ticks), np.empty(ticks)
    clock = time.perf_counter
    for i in range(ticks):
        start = clock()
        bench.tick(warmup + i)
        times[i] = clock() - start
        errors[i] = bench.error()
        if after is not None:
            after()
    return times, errors


def footprint(model, collision_model, frame: str) -> np.ndarray:
    """A sole's support points (4 x 3, in the frame's axes): the bottom corners of the
    bounding box of the collision geometry on the frame's joint (mesh vertices, or a
    primitive's bounding box; as wbik's Contact takes them), for the peers' support
    polygons and the feet check."""
    f = model.frames[model.getFrameId(frame)]
    points = []
    for g in collision_model.geometryObjects:
        if g.parentJoint == f.parentJoint:
            placement = f.placement.actInv(g.placement)
            V = _shape_points(g.geometry)
            points.append(V @ placement.rotation.T + placement.translation)
    P = np.vstack(points)
    lo, hi = P.min(axis=0), P.max(axis=0)
    return np.array([[x, y, lo[2]] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])])



def _shape_points(shape) -> np.ndarray:
    """Points whose bounding box is the shape's: a mesh's vertices, else its box's corners."""
    if hasattr(shape, "vertices"):
        return np.asarray(shape.vertices(), dtype=float).reshape(-1, 3)
    shape.computeLocalAABB()
    lo, hi = np.asarray(shape.aabb_local.min_), np.asarray(shape.aabb_local.max_)
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                     for z in (lo[2], hi[2])])


def convex_hull_xy(points: np.ndarray) -> np.ndarray:
    """The convex hull of 2-D points, its vertices counter-clockwise (monotone chain)."""
    P = sorted(map(tuple, np.asarray(points, dtype=float)[:, :2]))

    def half(seq):
        out = []
        for p in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(p)
        return out[:-1]

    return np.array(half(P) + half(reversed(P)))


class FeetCheck:
    """A run checked with plain Pinocchio (no solver code): how far the fixed frames drift
    from their start poses (max position, m, and angle, rad; per tick the largest over the
    frames), and how far the CoM's x-y projection stays inside the polygon of their
    footprints at the start (min, m; the unshrunk polygon, so >= the support margin while
    the polygon holds)."""

    LIMIT = 1e-6  # m: ticks whose drift exceeds this are counted

    def __init__(self, model, frames, footprints):
        self.model, self.data = model, model.createData()
        self.frame_ids = [model.getFrameId(f) for f in frames]
        self.footprints = footprints

    def reset(self, q: np.ndarray) -> None:
        pin.framesForwardKinematics(self.model, self.data, q)
        self.start = [self.data.oMf[i].copy() for i in self.frame_ids]
        world = [P @ T.rotation.T + T.translation for P, T in zip(self.footprints, self.start)]
        V = convex_hull_xy(np.vstack(world))
        edges = np.roll(V, -1, axis=0) - V
        self.normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)  # outward (ccw)
        self.normals /= np.linalg.norm(self.normals, axis=1)[:, None]
        self.offsets = np.sum(self.normals * V, axis=1)
        self.vertices = V
        self.position = self.angle = 0.0
        self.inside = np.inf
        self.drifts: list[float] = []  # per tick: the largest position drift over the frames

    def __call__(self, q: np.ndarray) -> None:
        model, data = self.model, self.data
        com = pin.centerOfMass(model, data, q)  # forward kinematics included
        pin.updateFramePlacements(model, data)
        drift = 0.0
        for i, pose in zip(self.frame_ids, self.start):
            error = pose.actInv(data.oMf[i])
            drift = max(drift, float(np.linalg.norm(error.translation)))
            self.angle = max(self.angle, float(np.linalg.norm(pin.log3(error.rotation))))
        self.position = max(self.position, drift)
        self.drifts.append(drift)
        self.inside = min(self.inside, float(np.min(self.offsets - self.normals @ com[:2])))

    def figures(self) -> dict:
        d = np.array(self.drifts)
        return {"feet_drift_m": self.position, "feet_drift_rad": self.angle,
                "feet_drift_median_m": float(np.median(d)),
                "feet_drift_p99_m": float(np.percentile(d, 99)),
                "ticks_over_limit": int(np.sum(d > self.LIMIT)),
                "com_inside_m": self.inside, "checked_ticks": len(d)}

    @staticmethod
    def line(f: dict) -> str:
        """The figures in one line."""
        return (f"feet drift max {f['feet_drift_m']:.2e} m / {f['feet_drift_rad']:.2e} rad, "
                f"median {f['feet_drift_median_m']:.1e} m, p99 {f['feet_drift_p99_m']:.1e} m, "
                f"{f['ticks_over_limit']} of {f['checked_ticks']} ticks over "
                f"{FeetCheck.LIMIT:.0e} m; CoM inside the support by >= "
                f"{1e3 * f['com_inside_m']:.1f} mm")
