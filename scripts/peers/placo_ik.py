"""PlaCo side of the converged-IK benchmark ("Converged-IK scenario" in BENCHMARKS.md).

Standalone: PlaCo 0.10.2 needs pin 3.8, so this runs in its own venv and imports neither wbik
nor pink, only ik_scenarios (numpy + Pinocchio). The targets come from the main process:

    /work/placo-venv/bin/python scripts/peers/placo_ik.py NAME --targets FILE.npz [--json]
    /work/placo-venv/bin/python scripts/peers/placo_ik.py NAME -n 200     # make its own targets

Each target is solved from the scenario's start posture by iterating PlaCo's KinematicsSolver:
one iteration = solver.solve(True) (update the tasks, build and solve the QP, integrate
robot.state.q), robot.update_kinematics(), then test the pose. When an attempt stalls (no
progress, or too many iterations) it restarts from a random configuration inside the limits
(seeded pool, drawn before timing); it stops at success or when the budget (5 ms) is spent.

Set-up, and how it matches the scenario's model (ik_scenarios.build_model):
- placo.RobotWrapper loads the URDF of example-robot-data's loader (meshes resolved through
  ROS_PACKAGE_PATH) and always adds a free flyer: it is masked (mask_fbase(True)) and placed
  where the scenario's model has its root (the identity for the arms, TALOS's half_sitting base).
- Locked joints are masked DoFs (hard dq = 0), held at their start value; for TALOS that is every
  joint but arm_left_1..7. The solution is mapped back to the scenario's model q (by joint name),
  and success is re-checked there with Pinocchio's FK (iks.is_success) after the clock stops.
- Continuous joints (kinova 1, 4, 6) are (cos, sin) in PlaCo's state as in Pinocchio; PlaCo
  0.10.2 leaves them unbounded and puts the joint-limit rows on the right v indices (checked).
- Frame task = PlaCo's position task (world frame) + orientation task, weights 1 / 1 (PlaCo's
  weights multiply the squared residual; 1 is 1 either way). Each iteration is a full step.
- PlaCo bounds q + dq to the joint limits exactly (no gain).
- A step bound, max_step = 0.7: PlaCo's velocity limits set to 1 rad/s on every joint
  (robot.set_velocity_limits(1.0)) with solver.dt = 0.7, so the QP bounds each |dq_i| by 0.7
  (a box trust region). It halves the iterations from far starts and lifts the success rate
  (without it, --max-step 0, N = 1000: ur5 / panda / kinova / talos 98.7 / 98.9 / 99.9 /
  99.9 % and 1.3-3x the median time).
- No damping task (regularization = 0; PlaCo's own problem.regularization stays at its default
  1e-8): a RegularizationTask (soft dq = 0) of weight 1e-8 ... 1e-4 did not help, 1e-4 hurts.
- Restart after 25 iterations of an attempt, or as soon as the error (|dp| + |R - R*|_F / 2) is
  not below 0.9 x the best error seen before the last 4 iterations.
  Chosen by a sweep on other targets (seed 123, N = 300 a robot) with the budget replaced by
  400 iterations (~5 ms here; --max-total-iterations).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import ik_scenarios as iks  # noqa: E402  (sets pin.WITH_COLLISION for pin 3.8)

import pinocchio as pin  # noqa: E402
from example_robot_data import robots_loader  # noqa: E402

import placo  # noqa: E402, F401
from placo_tick import placo_robot  # noqa: E402  (beside this file)

# Seed of the restart configurations: not the targets' seed (their generating configurations
# would then be among the restarts).
RESTART_SEED = 1_000_003

DEFAULTS = {  # chosen by a sweep (see the module docstring)
    "regularization": 0.0,  # weight of a dq = 0 task (PlaCo's RegularizationTask), 0: none
    "max_step": 0.7,  # if > 0, |dq_i| <= max_step per iteration (a trust region)
    "max_iterations": 25,  # per attempt, before a restart
    "stall_ratio": 0.9,  # restart if the error is not below stall_ratio x the best error
    "stall_window": 4,  # ... before the last stall_window iterations
    "max_total_iterations": 0,  # if > 0, also stop after that many iterations (for tuning:
    # a deterministic stand-in for the wall-time budget on a noisy machine)
}


class PlacoIK:
    """A converged-IK solver for one robot of IK_ROBOTS, built on PlaCo."""

    def __init__(self, name: str, seed: int = RESTART_SEED, pool: int = 4096, **options):
        self.name = name
        self.options = opts = {**DEFAULTS, **options}
        spec = iks.IK_ROBOTS[name]
        # The scenario's model (pin 3.8 here), for the start posture, the restarts and the check.
        self.ref_model, q_start = iks.build_model(name)
        self.ref_data = self.ref_model.createData()
        self.ref_frame_id = self.ref_model.getFrameId(spec.frame)
        self.frame = spec.frame

        loader = robots_loader.loader(spec.robot)
        self.robot = robot = placo_robot(loader)
        model = robot.model

        # PlaCo's state at the start posture: every joint of the full robot at its q0 (the
        # locked ones stay there), the free flyer at the scenario's root placement, the chain's
        # joints at q_start.
        full = loader.robot
        q = pin.neutral(model)
        if full.model.joints[1].shortname() == "JointModelFreeFlyer":
            q[:7] = full.q0[:7]
        for j in range(1, full.model.njoints):
            jname = full.model.names[j]
            if jname == "root_joint":
                continue
            k = model.getJointId(jname)
            q[model.idx_qs[k] : model.idx_qs[k] + model.nqs[k]] = (
                full.q0[full.model.idx_qs[j] : full.model.idx_qs[j] + full.model.nqs[j]])
        # Index map: PlaCo q[placo_idx] <-> scenario q.
        idx = []
        for j in range(1, self.ref_model.njoints):
            k = model.getJointId(self.ref_model.names[j])
            if k >= model.njoints:
                raise ValueError(f"PlaCo's model has no joint {self.ref_model.names[j]}")
            idx.extend(range(model.idx_qs[k], model.idx_qs[k] + model.nqs[k]))
        self.placo_idx = np.array(idx)
        q[self.placo_idx] = q_start
        self.q_start = q
        chain = set(self.ref_model.names[1:])
        self.masked = [n for n in robot.joint_names() if n not in chain]

        self.solver = solver = placo.KinematicsSolver(robot)
        solver.mask_fbase(True)
        for jname in self.masked:
            solver.mask_dof(jname)
        solver.enable_joint_limits(True)
        # The step bound is PlaCo's velocity limit, 1 rad/s (or m/s) on every joint, with
        # solver.dt = max_step: the QP then bounds each dq_i by max_step.
        if opts["max_step"] > 0:
            robot.set_velocity_limits(1.0)
            solver.dt = opts["max_step"]
            solver.enable_velocity_limits(True)
        else:
            solver.enable_velocity_limits(False)
        self._set_state(self.q_start)
        self.task = solver.add_frame_task(self.frame, robot.get_T_world_frame(self.frame))
        self.task.configure(self.frame, "soft", 1.0, 1.0)
        if opts["regularization"] > 0:
            solver.add_regularization_task(opts["regularization"])

        # Restart configurations, drawn once (not timed), in PlaCo's layout.
        self.restarts_pool = np.tile(self.q_start, (pool, 1))
        pool_q = iks.random_configurations(self.ref_model, pool, seed)
        self.restarts_pool[:, self.placo_idx] = pool_q
        self.next_restart = 0

    def _set_state(self, q: np.ndarray) -> None:
        self.robot.state.q = q
        self.robot.update_kinematics()

    def scenario_q(self) -> np.ndarray:
        """The current PlaCo state as a configuration of the scenario's model."""
        return np.asarray(self.robot.state.q)[self.placo_idx]

    def solve(self, T_target) -> tuple[bool, float, int, int]:
        """Solve for one 4x4 target: (success, seconds, iterations, restarts)."""
        clock = time.perf_counter
        start = clock()
        deadline = start + iks.BUDGET_S
        T_target = np.asarray(T_target, dtype=float)
        p_target, R_target = T_target[:3, 3].copy(), T_target[:3, :3].copy()
        opts = self.options
        max_iterations, window = opts["max_iterations"], opts["stall_window"]
        stall_ratio = opts["stall_ratio"]
        max_total = opts["max_total_iterations"] or np.inf
        robot, solver, frame = self.robot, self.solver, self.frame
        self.task.T_world_frame = T_target
        self._set_state(self.q_start)
        iterations = restarts = attempt_iterations = 0
        history: list[float] = []
        ok = False
        while True:
            T = robot.get_T_world_frame(frame)
            p, R = T[:3, 3], T[:3, :3]
            if iks.converged(p_target, R_target, p, R):
                ok = True
                break
            if clock() > deadline or iterations >= max_total:
                break
            history.append(iks.tracking_error(p_target, R_target, p, R))
            if iks.stalled(history, attempt_iterations, max_iterations, window, stall_ratio):
                self._set_state(self.restarts_pool[self.next_restart % len(self.restarts_pool)])
                self.next_restart += 1
                restarts += 1
                attempt_iterations = 0
                history = []
                continue
            try:
                solver.solve(True)
            except RuntimeError:  # infeasible QP: restart elsewhere
                attempt_iterations = max_iterations
                continue
            robot.update_kinematics()
            iterations += 1
            attempt_iterations += 1
        seconds = clock() - start
        if ok:
            ok = iks.is_success(self.ref_model, self.ref_data, self.ref_frame_id, T_target,
                                self.scenario_q())
        return ok, seconds, iterations, restarts


def run(name: str, targets, **options) -> dict:
    """Solve every target (n x 4 x 4): success_rate (%), median_ms, mean_ms (all targets, a
    failure counting with the time it used), the same over the successes only, mean iterations
    and restarts."""
    ik = PlacoIK(name, **options)
    targets = np.asarray(targets)
    ik.solve(targets[0])  # warm-up
    ik.next_restart = 0
    results = [ik.solve(T) for T in targets]
    r = iks.summarize([x[0] for x in results], [x[1] for x in results])
    r.update(name=name,
             iterations_mean=float(np.mean([x[2] for x in results])),
             restarts_mean=float(np.mean([x[3] for x in results])))
    return r


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("name", choices=sorted(iks.IK_ROBOTS))
    parser.add_argument("--targets", help=".npz written by ik_scenarios.save_targets")
    parser.add_argument("-n", type=int, default=iks.N_TARGETS, help="without --targets")
    parser.add_argument("--seed", type=int, default=iks.SEED, help="without --targets")
    parser.add_argument("--json", action="store_true", help="print one JSON line")
    for key, value in DEFAULTS.items():
        parser.add_argument("--" + key.replace("_", "-"), type=type(value), default=value)
    args = parser.parse_args()
    if args.targets:
        name, poses, _ = iks.load_targets(args.targets)
        if name != args.name:
            sys.exit(f"{args.targets} holds targets for {name}, not {args.name}")
    else:
        poses, _ = iks.make_targets(args.name, args.n, args.seed)
    r = run(args.name, poses, **{key: getattr(args, key) for key in DEFAULTS})
    if args.json:
        head = ("name", "success_rate", "median_ms", "mean_ms", "n")
        print(json.dumps({**{k: r[k] for k in head},
                          **{k: v for k, v in r.items() if k not in head}}))
    else:
        print(f"placo {args.name:7} {r['success_rate']:5.1f} % median {r['median_ms']:.3f} ms "
              f"mean {r['mean_ms']:.3f} ms (successes: median {r['median_ms_success']:.3f} mean "
              f"{r['mean_ms_success']:.3f}) iterations {r['iterations_mean']:.1f} restarts "
              f"{r['restarts_mean']:.2f} n {r['n']}")


if __name__ == "__main__":
    main()
