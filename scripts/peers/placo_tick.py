"""PlaCo side of the per-tick benchmark ("Tick scenarios" in BENCHMARKS.md).

Standalone: PlaCo 0.10.2 needs pin 3.8, so this runs in its own venv and imports neither wbik
nor pink, only tick_scenarios (numpy + Pinocchio):

    /work/placo-venv/bin/python scripts/peers/placo_tick.py talos [--ticks 2000] [--warmup 50]
        [--json]

One tick: move the targets to t = k DT, solver.solve(True) (builds and solves the QP, integrates
robot.state.q), robot.update_kinematics(), measure the tracking error.

Equivalence with the Pink side (Pink costs c, see tick_scenarios):
- Weights. PlaCo adds `weight * A^T A` / `weight * A^T b` of each soft task to the QP, i.e. the
  objective is sum_i w_i ||A_i dq - b_i||^2: the weight multiplies the *squared* residual, while
  a Pink cost c enters as c^2 ||J dq + e||^2. Hence w = c^2: moving frames 1 / 1, feet 100 / 100,
  CoM 1, posture (joints task over every actuated joint) 1e-6.  Checked empirically: two soft
  position tasks on one frame with weights 1 and 3 and targets 0 and d move it by 0.75 d.
- PlaCo's own Tikhonov term (`problem.regularization`, default 1e-8) is set to Pink's damping
  1e-12, for the same Hessian.
- A PlaCo frame task is a position task (world frame) plus a separate orientation task, where
  Pink uses one SE(3) log error; same optimum for the small errors here.
- Joint limits: PlaCo bounds q + dq to [q_min, q_max] on the actuated joints only (the floating
  base is never limited); Pink uses a gain 0.5 on the distance to the limit.
- PlaCo always adds a floating base: for ur5 / panda it is masked (mask_fbase), and the panda's
  locked fingers are masked DoFs (hard dq = 0 for each, held at q0), hence nv 6 and 7.
- Contacts (talos_contacts): each sole is a frame task configured "hard" (PlaCo makes its
  position and orientation tasks equality constraints of the QP), held at its start pose, and
  the CoM is kept inside the support polygon by `add_com_polygon_constraint` (hard, margin
  0.02 m): the hull of the soles' footprints at the start (the bottom corners of the bounding
  box of each sole's collision mesh, as wbik's Contact takes them), clockwise as PlaCo wants.
  PlaCo's polygon rows bound the CoM after the step (n . (c + J dq) <= b - margin), no damper.
- Feet check (scenarios with fixed feet): after each tick, untimed, plain Pinocchio forward
  kinematics on PlaCo's model gives each sole's drift from its start pose and the CoM's
  distance inside that polygon (see tick_scenarios.FeetCheck).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import tick_scenarios as ts  # noqa: E402

if not hasattr(pin, "WITH_COLLISION"):  # example-robot-data-loaders 5.0 reads it; pin 3.8 lacks it
    pin.WITH_COLLISION = False
from example_robot_data import robots_loader  # noqa: E402

import placo  # noqa: E402

NOT_JOINTS = ("universe", "root_joint")  # names in model.names that are no URDF joint



def placo_robot(loader):
    """PlaCo's RobotWrapper of an example-robot-data loader's URDF. Its meshes are
    package://example-robot-data/... URIs, so the share folder goes on ROS_PACKAGE_PATH."""
    share = os.path.normpath(os.path.join(loader.model_path, "..", ".."))
    paths = [p for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    if share not in paths:
        os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join([share, *paths])
    return placo.RobotWrapper(loader.df_path, placo.Flags.ignore_collisions)

class PlacoTick:
    """A scenario set up in PlaCo, stepped one tick at a time."""

    def __init__(self, scenario_name: str):
        self.scenario = sc = ts.SCENARIOS[scenario_name]
        loader = robots_loader.loader(sc.robot)  # pin 3.8 model + SRDF q0, and the URDF path
        ref_model = loader.robot.model
        q_ref = ts.start_configuration(sc, ref_model, loader.robot.q0)
        floating = ref_model.joints[1].shortname() == "JointModelFreeFlyer"

        self.robot = robot = placo_robot(loader)
        model = robot.model
        q = pin.neutral(model)  # PlaCo's model: free flyer + the URDF's joints
        if floating:
            q[:7] = q_ref[:7]
        joints = [n for n in ref_model.names if n not in NOT_JOINTS]
        for name in joints:
            i_ref = ref_model.idx_qs[ref_model.getJointId(name)]
            q[model.idx_qs[model.getJointId(name)]] = q_ref[i_ref]
        self.q_start = q

        self.solver = solver = placo.KinematicsSolver(robot)
        solver.dt = ts.DT
        solver.problem.regularization = 1e-12
        solver.mask_fbase(not floating)
        for name in sc.locked_joints:
            solver.mask_dof(name)
        self.nv = model.nv - (0 if floating else 6) - len(sc.locked_joints)
        solver.enable_joint_limits(True)
        solver.enable_velocity_limits(sc.velocity_limits)

        self._reset_state()
        self.moving = []
        for frame, sign in sc.moving:
            T0 = robot.get_T_world_frame(frame)
            task = solver.add_frame_task(frame, T0)
            task.configure(frame, "soft", ts.HAND_COST**2, ts.HAND_COST**2)
            self.moving.append((task.position(), frame, sign, T0[:3, 3].copy()))
        for frame in sc.fixed:  # weighted feet, or hard contacts (equality constraints)
            task = solver.add_frame_task(frame, robot.get_T_world_frame(frame))
            task.configure(frame, "hard" if sc.contacts else "soft", ts.FOOT_COST**2,
                           ts.FOOT_COST**2)
        self.check = None
        if sc.fixed:
            footprints = [ts.footprint(ref_model, loader.robot.collision_model, f)
                          for f in sc.fixed]
            self.check = ts.FeetCheck(model, sc.fixed, footprints)
            self.check.reset(self.q_start)
        if sc.support_margin is not None:  # the hull at the start, clockwise
            polygon = [v.copy() for v in self.check.vertices[::-1]]
            solver.add_com_polygon_constraint(polygon, sc.support_margin).configure(
                "support_polygon", "hard")
        if sc.com:
            solver.add_com_task(robot.com_world()).configure("com", "soft", ts.COM_COST**2)
        posture = solver.add_joints_task()
        posture.set_joints(
            {n: float(robot.get_joint(n)) for n in joints if n not in sc.locked_joints}
        )
        posture.configure("posture", "soft", ts.POSTURE_COST**2)

    def _reset_state(self) -> None:
        self.robot.state.q = self.q_start.copy()
        self.robot.state.qd = np.zeros(self.robot.model.nv)
        self.robot.update_kinematics()

    def reset(self) -> None:
        """Back to the start configuration, time 0, moving targets at their start value."""
        self._reset_state()
        for position_task, _, _, p0 in self.moving:
            position_task.target_world = p0
        if self.check is not None:
            self.check.reset(self.q_start)

    def after_tick(self) -> None:
        """The untimed check after a tick (feet drift, CoM inside the support)."""
        if self.check is not None:
            self.check(self.robot.state.q)

    def tick(self, k: int) -> None:
        """Run tick k: the moving frames' target positions, solve (and integrate), update the
        kinematics."""
        t = k * ts.DT
        self.targets = []
        for position_task, _, sign, p0 in self.moving:
            target = ts.moving_target(p0, sign, t)
            position_task.target_world = target
            self.targets.append(target)
        self.solver.solve(True)
        self.robot.update_kinematics()

    def error(self) -> float:
        """The mean position error (m) of the moving frames after the last tick."""
        return ts.mean_distance([self.robot.get_T_world_frame(frame)[:3, 3]
                                 for _, frame, _, _ in self.moving], self.targets)


def run(scenario_name: str, ticks: int = ts.TIMED_TICKS, warmup: int = ts.WARMUP_TICKS) -> dict:
    """Time `ticks` ticks after `warmup` untimed ones: median / p99 (us), error mean / max (mm)."""
    bench = PlacoTick(scenario_name)
    times, errors = ts.time_ticks(bench, ticks, warmup)
    out = {
        "scenario": scenario_name,
        "median_us": 1e6 * float(np.median(times)),
        "p99_us": 1e6 * float(np.percentile(times, 99)),
        "err_mean_mm": 1e3 * float(errors.mean()),
        "err_max_mm": 1e3 * float(errors.max()),
        "nv": bench.nv,
    }
    if bench.check is not None:  # over the warm-up and timed ticks
        out.update(bench.check.figures())
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("scenario", choices=sorted(ts.SCENARIOS))
    parser.add_argument("--ticks", type=int, default=ts.TIMED_TICKS)
    parser.add_argument("--warmup", type=int, default=ts.WARMUP_TICKS)
    parser.add_argument("--json", action="store_true", help="print one JSON line")
    args = parser.parse_args()
    r = run(args.scenario, args.ticks, args.warmup)
    if args.json:
        print(json.dumps(r))
    else:
        print(
            f"placo {r['scenario']:6} nv {r['nv']:2}: median {r['median_us']:.0f} us, "
            f"p99 {r['p99_us']:.0f} us, error mean {r['err_mean_mm']:.4f} / "
            f"max {r['err_max_mm']:.4f} mm"
        )
        if "feet_drift_m" in r:
            print("  " + ts.FeetCheck.line(r))


if __name__ == "__main__":
    main()
