"""The tick scenarios of BENCHMARKS.md, as plain data shared by wbik's and the peers' sides.

Only numpy and Pinocchio are needed here, so the PlaCo side (its own venv, pin 3.8) can import
this file too.  Weights follow Pink's convention: a *cost* c enters the objective squared,
c^2 * ||residual||^2.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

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
    return p0 + AMPLITUDE * np.array([0.0, sign * np.sin(OMEGA * t), 1.0 - np.cos(OMEGA * t)])
