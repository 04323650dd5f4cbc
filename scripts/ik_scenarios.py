"""The converged-IK scenario of BENCHMARKS.md (TRAC-IK style), as data shared by every side.

For each robot: N configurations drawn uniformly inside the joint limits (fixed seed), the
pose of the end-effector frame at each by forward kinematics as the targets, each solved from
the robot's start posture. Success = position error < SUCCESS_POS (m) and orientation error
(angle of R_target^T R) < SUCCESS_ROT (rad), the solution inside the joint limits, within
BUDGET_S of wall time per target (restarts allowed within the budget).

Only numpy and Pinocchio are used, so the PlaCo side (its own venv, pin 3.8) imports this file
too. The main process generates the targets once and hands them to the other venv as an .npz:

    poses, qs = make_targets("panda", n=1000, seed=0)
    save_targets(path, "panda", poses, qs, seed=0)
    ...
    name, poses, qs = load_targets(path)            # in the other process

Models (`build_model`), all fixed base:
- ur5: the whole arm, 6 DoF, start = example-robot-data's q0 (zeros: stretched, singular).
- panda: the fingers locked at q0 (pin.buildReducedModel), 7 DoF, start = q0 ("ready").
- kinova (Jaco j2s6s200): 6 DoF, joints 1, 4 and 6 continuous (nq 9, nv 6). Start = the SRDF's
  "arm_up" q0 with joint 3 moved from -1.5707 to -1.5707 + 2 pi = 4.7125, inside its limits
  [0.33, 5.95] (the same posture: joint values of limited revolute joints outside their limits
  are wrapped by a multiple of 2 pi when that brings them inside).
- talos: every joint locked at half_sitting (the free flyer included, so the chain hangs at
  the half_sitting base pose, z = 1.019) except arm_left_1_joint .. arm_left_7_joint, 7 DoF.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

if not hasattr(pin, "WITH_COLLISION"):  # example-robot-data-loaders 5.0 reads it; pin 3.8 lacks it
    pin.WITH_COLLISION = False

SUCCESS_POS = 1e-5  # m
SUCCESS_ROT = 1e-4  # rad
BUDGET_S = 0.005  # wall time per target
LIMIT_TOL = 1e-9  # a solution may sit this far past a joint limit (rad or m) and still count
N_TARGETS = 1000
SEED = 0

_COS_ROT = float(np.cos(SUCCESS_ROT))
_POS2 = SUCCESS_POS**2


class IKRobot(NamedTuple):
    robot: str  # example-robot-data name
    frame: str  # end-effector frame
    keep: tuple[str, ...] | None = None  # if given, lock every other joint
    lock: tuple[str, ...] = ()  # joints locked at the start posture


IK_ROBOTS = {
    "ur5": IKRobot("ur5", "tool0"),
    "panda": IKRobot("panda", "panda_hand", lock=("panda_finger_joint1", "panda_finger_joint2")),
    "kinova": IKRobot("kinova", "j2s6s200_end_effector"),
    "talos": IKRobot(
        "talos", "gripper_left_base_link", keep=tuple(f"arm_left_{i}_joint" for i in range(1, 8))
    ),
}


def load_full(name: str):
    """example-robot-data's RobotWrapper of the scenario's robot (full model, q0)."""
    import example_robot_data

    return example_robot_data.load(IK_ROBOTS[name].robot)


def locked_joints(name: str, full_model: pin.Model) -> list[str]:
    """Names of the joints of `full_model` that the scenario locks."""
    spec = IK_ROBOTS[name]
    names = [n for n in list(full_model.names)[1:]]
    if spec.keep is not None:
        missing = set(spec.keep) - set(names)
        if missing:
            raise ValueError(f"{name}: no joint {sorted(missing)}")
        return [n for n in names if n not in spec.keep]
    return list(spec.lock)


def _wrap_into_limits(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """Shift 1-DoF revolute joints outside their limits by k 2 pi when that lands inside."""
    q = q.copy()
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nq != 1 or not joint.shortname().startswith("JointModelR"):
            continue
        i = joint.idx_q
        lo, hi = model.lowerPositionLimit[i], model.upperPositionLimit[i]
        if lo <= q[i] <= hi:
            continue
        for k in (1, -1, 2, -2):
            if lo <= q[i] + 2 * np.pi * k <= hi:
                q[i] += 2 * np.pi * k
                break
    return q


def build_model(name: str) -> tuple[pin.Model, np.ndarray]:
    """The scenario's model (locked joints removed) and its start configuration q_start."""
    full = load_full(name)
    model, q0 = full.model, np.array(full.q0, dtype=float)
    locked = locked_joints(name, model)
    if locked:
        ids = [model.getJointId(n) for n in locked]
        reduced = pin.buildReducedModel(model, ids, q0)
        q = np.concatenate(
            [
                q0[model.idx_qs[model.getJointId(n)] :][: reduced.nqs[j]]
                for j, n in enumerate(reduced.names)
                if j > 0
            ]
        )
        model = reduced
    else:
        q = q0
    return model, _wrap_into_limits(model, q)


def joint_layout(model: pin.Model) -> list[tuple[str, str, int, int]]:
    """(name, kind, idx_q, idx_v) per joint; kind "bounded" (nq = nv = 1) or "continuous"."""
    layout = []
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nq == 1 and joint.nv == 1:
            kind = "bounded"
        elif joint.nq == 2 and joint.nv == 1:  # JointModelRUB{X,Y,Z}: (cos, sin)
            kind = "continuous"
        else:
            raise ValueError(f"joint {model.names[j]} ({joint.shortname()}) is not handled")
        layout.append((model.names[j], kind, joint.idx_q, joint.idx_v))
    return layout


def random_configurations(model: pin.Model, n: int, seed: int) -> np.ndarray:
    """n configurations (n x nq): bounded joints uniform within their limits, continuous
    joints at an angle uniform in [-pi, pi] stored as (cos, sin)."""
    rng = np.random.default_rng(seed)
    qs = np.empty((n, model.nq))
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    for _, kind, iq, _ in joint_layout(model):
        if kind == "bounded":
            if not (np.isfinite(lo[iq]) and np.isfinite(hi[iq]) and hi[iq] > lo[iq]):
                raise ValueError(f"joint at q[{iq}] has no finite limits")
            qs[:, iq] = rng.uniform(lo[iq], hi[iq], n)
        else:
            angle = rng.uniform(-np.pi, np.pi, n)
            qs[:, iq] = np.cos(angle)
            qs[:, iq + 1] = np.sin(angle)
    return qs


def frame_pose(model: pin.Model, data: pin.Data, frame_id: int, q: np.ndarray) -> np.ndarray:
    """4x4 world pose of a frame at q."""
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[frame_id].homogeneous.copy()


def make_targets(
    name: str, n: int = N_TARGETS, seed: int = SEED, model: pin.Model | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(poses n x 4 x 4, qs n x nq): random configurations and their end-effector poses."""
    if model is None:
        model, _ = build_model(name)
    data = model.createData()
    frame_id = model.getFrameId(IK_ROBOTS[name].frame)
    if frame_id >= model.nframes:
        raise ValueError(f"{name}: no frame {IK_ROBOTS[name].frame}")
    qs = random_configurations(model, n, seed)
    poses = np.stack([frame_pose(model, data, frame_id, q) for q in qs])
    return poses, qs


def save_targets(path, name: str, poses: np.ndarray, qs: np.ndarray | None = None,
                 seed: int | None = None) -> None:
    """Write the targets of robot `name` to an .npz (read back with load_targets)."""
    np.savez(
        path,
        name=np.array(name),
        frame=np.array(IK_ROBOTS[name].frame),
        poses=np.asarray(poses, dtype=float),
        qs=np.asarray(qs if qs is not None else np.empty((0, 0)), dtype=float),
        seed=np.array(-1 if seed is None else seed),
    )


def load_targets(path) -> tuple[str, np.ndarray, np.ndarray]:
    """(name, poses n x 4 x 4, qs n x nq) as written by save_targets."""
    with np.load(path) as f:
        return str(f["name"]), f["poses"].copy(), f["qs"].copy()


def pose_errors(T_target, T) -> tuple[float, float]:
    """(position error in m, orientation error in rad = angle of R_target^T R).

    Accepts 4x4 arrays or pin.SE3. The angle uses atan2(|axis|, cos) for accuracy near 0.
    """
    if isinstance(T_target, pin.SE3):
        T_target = T_target.homogeneous
    if isinstance(T, pin.SE3):
        T = T.homogeneous
    T_target, T = np.asarray(T_target), np.asarray(T)
    R = T_target[:3, :3].T @ T[:3, :3]
    s = 0.5 * np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    c = 0.5 * (np.trace(R) - 1.0)
    return float(np.linalg.norm(T[:3, 3] - T_target[:3, 3])), float(np.arctan2(s, c))


def converged(p_target: np.ndarray, R_target: np.ndarray, p: np.ndarray, R: np.ndarray) -> bool:
    """Cheap success test on the pose only, for inner loops (same thresholds as pose_errors:
    |p - p*|^2 < SUCCESS_POS^2 and cos(angle) = (tr(R*^T R) - 1) / 2 > cos(SUCCESS_ROT); the
    cosine test resolves angles down to ~1e-7 rad, far below SUCCESS_ROT)."""
    d = p - p_target
    if d @ d >= _POS2:
        return False
    return 0.5 * (float(np.sum(R_target * R)) - 1.0) > _COS_ROT


def tracking_error(p_target: np.ndarray, R_target: np.ndarray, p: np.ndarray,
                   R: np.ndarray) -> float:
    """A scalar pose error for the peers' restart rule: |p - p*| + 0.5 |R - R*|_F."""
    d = p - p_target
    return float(np.sqrt(d @ d)) + 0.5 * float(np.sum((R - R_target) ** 2)) ** 0.5


def stalled(history: list[float], attempt_iterations: int, max_iterations: int, window: int,
            stall_ratio: float) -> bool:
    """The peers' restart rule: too many iterations in this attempt, or the last error not
    below stall_ratio times the best one seen before the last `window` iterations."""
    return attempt_iterations >= max_iterations or (
        len(history) > window and history[-1] > stall_ratio * min(history[:-window]))


def within_limits(model: pin.Model, q: np.ndarray, tol: float = LIMIT_TOL) -> bool:
    """True when every bounded joint of `model` is inside its limits (up to tol)."""
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    idx = [iq for _, kind, iq, _ in joint_layout(model) if kind == "bounded"]
    return bool(np.all(q[idx] >= lo[idx] - tol) and np.all(q[idx] <= hi[idx] + tol))


def is_success(model: pin.Model, data: pin.Data, frame_id: int, T_target, q: np.ndarray) -> bool:
    """The benchmark's success test of a solution q (pose by Pinocchio FK, and limits)."""
    pos, rot = pose_errors(T_target, frame_pose(model, data, frame_id, q))
    return pos < SUCCESS_POS and rot < SUCCESS_ROT and within_limits(model, q)


def summarize(successes, times_s) -> dict:
    """success_rate (%), median_ms / mean_ms over all targets (a failure counts with the time it
    used, ~BUDGET_S), and median_ms_success / mean_ms_success over the successes only."""
    ok = np.asarray(successes, dtype=bool)
    t = 1e3 * np.asarray(times_s, dtype=float)
    return {
        "success_rate": 100.0 * float(ok.mean()),
        "median_ms": float(np.median(t)),
        "mean_ms": float(t.mean()),
        "median_ms_success": float(np.median(t[ok])) if ok.any() else float("nan"),
        "mean_ms_success": float(t[ok].mean()) if ok.any() else float("nan"),
        "n": int(ok.size),
    }


if __name__ == "__main__":
    for robot_name in IK_ROBOTS:
        m, q_start = build_model(robot_name)
        P, Q = make_targets(robot_name, n=3)
        print(robot_name, f"nq {m.nq} nv {m.nv}", "start in limits:", within_limits(m, q_start),
              "q_start", np.round(q_start, 4), "first target p", np.round(P[0, :3, 3], 4))
