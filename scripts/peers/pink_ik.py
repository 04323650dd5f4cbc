"""Pink side of the converged-IK benchmark ("Converged-IK scenario" in BENCHMARKS.md).

Each target is solved from the scenario's start posture by iterating Pink's differential IK:
one iteration = `pink.solve_ik` (a FrameTask on the end-effector, ConfigurationLimit), then
integrate the displacement and update the configuration (forward kinematics, Jacobians, frame
placements), then test the pose. When an attempt stalls (no progress, or too many iterations)
the solver restarts from a random configuration inside the limits (seeded pool, drawn before
timing); it stops at success or when the wall-time budget (5 ms) is spent.

    .venv/bin/python scripts/peers/pink_ik.py                  # all robots, N = 1000
    .venv/bin/python scripts/peers/pink_ik.py panda kinova -n 200 --solver quadprog [--json]
    .venv/bin/python scripts/peers/pink_ik.py --targets /tmp/panda.npz    # from save_targets

Configuration (DEFAULTS), chosen by a sweep on other targets (seed 123, N = 300 a robot) with
the budget replaced by 45 iterations (~5 ms here; --max-total-iterations), scoring the mean
success rate over the four robots:
- FrameTask, position and orientation costs 1, task gain 1: every iteration is a full
  Gauss-Newton step on the SE(3) log error. dt = 1 and has no effect: Pink's QP is in the
  displacement Delta q, solve_ik returns Delta q / dt and we integrate v dt (only a velocity
  limit reads dt, see max_step).
- Levenberg-Marquardt damping on the frame task, lm_damping = 0.03: mu = 0.03 |error|^2 is added
  to the Hessian, so a large error gives a short, well-conditioned step (the UR5 starts at its
  singular zero posture) and the full Newton step returns near the solution (mu -> 0: no bias).
  Swept 0, 1e-3, 1e-2, 3e-2, 0.1, 0.3, 1: 0 costs ~5 points on the UR5, >= 0.1 slows all.
  No posture task (it would bias a 6-DoF arm's converged pose); Tikhonov damping 1e-12 (Pink's
  default) only keeps the QP strictly convex.
- ConfigurationLimit with Pink's default gain 0.5 (0.9 was 5-10 points worse on the UR5).
- No step bound (max_step = 0). A box |Delta q_i| <= s (Pink's VelocityLimit at 1 rad/s with
  dt = s) was swept for s = 0.2 ... 1: no gain for Pink (LM damping already shortens far steps)
  and a bigger QP.
- Restart after 20 iterations of an attempt, or as soon as the error (|dp| + |R - R*|_F / 2) is
  not below 0.5 x the best error seen before the last 3 iterations.
- QP solver: daqp by default; quadprog is as good or slightly faster here (--solver).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import qpsolvers
from pink import Configuration, solve_ik
from pink.exceptions import NoSolutionFound, NotWithinConfigurationLimits
from pink.limits import ConfigurationLimit, VelocityLimit
from pink.tasks import FrameTask

_SCRIPTS = str(Path(__file__).resolve().parents[1])
if _SCRIPTS not in sys.path:
    sys.path.insert(0, _SCRIPTS)
import ik_scenarios as iks  # noqa: E402

SOLVERS = ("daqp", "quadprog", "proxqp")
# proxqp's default tolerance lets a joint creep past a limit it sits on (see pink_tick.py).
SOLVER_OPTIONS = {"proxqp": {"eps_abs": 1e-9}}

# Seed of the restart configurations: not the targets' seed (their generating configurations
# would then be among the restarts).
RESTART_SEED = 1_000_003

DEFAULTS = {  # chosen by a sweep (see the module docstring)
    "lm_damping": 0.03,
    "damping": 1e-12,
    "limit_gain": 0.5,
    "max_step": 0.0,  # if > 0, |Delta q_i| <= max_step per iteration (a trust region)
    "max_iterations": 20,  # per attempt, before a restart
    "stall_ratio": 0.5,  # restart if the error is not below stall_ratio x the best error
    "stall_window": 3,  # ... before the last stall_window iterations
    "max_total_iterations": 0,  # if > 0, also stop after that many iterations (for tuning:
    # a deterministic stand-in for the wall-time budget on a noisy machine)
}


class PinkIK:
    """A converged-IK solver for one robot of IK_ROBOTS, built on Pink."""

    def __init__(self, name: str, solver: str = "daqp", seed: int = RESTART_SEED,
                 pool: int = 4096, **options):
        self.name = name
        self.solver = solver
        self.solver_options = SOLVER_OPTIONS.get(solver, {})
        self.options = opts = {**DEFAULTS, **options}
        self.model, self.q_start = iks.build_model(name)
        self.data = self.model.createData()
        self.check_data = self.model.createData()
        self.frame = iks.IK_ROBOTS[name].frame
        self.frame_id = self.model.getFrameId(self.frame)
        self.configuration = Configuration(self.model, self.data, self.q_start)
        self.task = FrameTask(self.frame, position_cost=1.0, orientation_cost=1.0,
                              lm_damping=opts["lm_damping"], gain=1.0)
        self.limits = [ConfigurationLimit(self.model, config_limit_gain=opts["limit_gain"])]
        # The step bound is Pink's VelocityLimit, 1 rad/s (or m/s) on every joint, with
        # dt = max_step: Delta q = v dt is then bounded by max_step.
        self.dt = 1.0
        if opts["max_step"] > 0:
            self.limits.append(VelocityLimit(self.model, np.ones(self.model.nv)))
            self.dt = opts["max_step"]
        # Restart configurations, drawn once (not timed), strictly inside the limits so that
        # Pink's check_limits and ConfigurationLimit start from a valid configuration.
        self.restarts_pool = iks.random_configurations(self.model, pool, seed)
        self.next_restart = 0

    def _restart_configuration(self) -> np.ndarray:
        q = self.restarts_pool[self.next_restart % len(self.restarts_pool)]
        self.next_restart += 1
        return q

    def solve(self, T_target) -> tuple[bool, float, int, int]:
        """Solve for one 4x4 target: (success, seconds, iterations, restarts).

        Success is re-checked after the clock stops with the benchmark's own test
        (iks.is_success: Pinocchio FK, pose errors, joint limits).
        """
        clock = time.perf_counter
        start = clock()
        deadline = start + iks.BUDGET_S
        T_target = np.asarray(T_target, dtype=float)
        p_target, R_target = T_target[:3, 3].copy(), T_target[:3, :3].copy()
        opts = self.options
        max_iterations, window = opts["max_iterations"], opts["stall_window"]
        stall_ratio, damping = opts["stall_ratio"], opts["damping"]
        max_total = opts["max_total_iterations"] or np.inf
        model, conf, task, fid = self.model, self.configuration, self.task, self.frame_id
        tasks, limits, dt = [task], self.limits, self.dt
        task.set_target(pin.SE3(R_target, p_target))
        conf.update(self.q_start)
        iterations = restarts = attempt_iterations = 0
        history: list[float] = []
        ok = False
        while True:
            oMf = conf.data.oMf[fid]
            p, R = oMf.translation, oMf.rotation
            if iks.converged(p_target, R_target, p, R):
                ok = True
                break
            if clock() > deadline or iterations >= max_total:
                break
            history.append(iks.tracking_error(p_target, R_target, p, R))
            if iks.stalled(history, attempt_iterations, max_iterations, window, stall_ratio):
                conf.update(self._restart_configuration())
                restarts += 1
                attempt_iterations = 0
                history = []
                continue
            try:
                v = solve_ik(conf, tasks, dt, solver=self.solver, damping=damping,
                             limits=limits, **self.solver_options)
            except (NoSolutionFound, NotWithinConfigurationLimits):  # restart elsewhere
                attempt_iterations = max_iterations
                continue
            conf.update(pin.integrate(model, conf.q, v * dt))
            iterations += 1
            attempt_iterations += 1
        seconds = clock() - start
        if ok:
            ok = iks.is_success(model, self.check_data, fid, T_target, conf.q)
        return ok, seconds, iterations, restarts


def run(name: str, targets, solver: str = "daqp", **options) -> dict:
    """Solve every target (n x 4 x 4): success_rate (%), median_ms, mean_ms (all targets, a
    failure counting with the time it used), the same over the successes only, mean iterations
    and restarts."""
    ik = PinkIK(name, solver, **options)
    targets = np.asarray(targets)
    ik.solve(targets[0])  # warm-up (imports, first QP)
    ik.next_restart = 0
    results = [ik.solve(T) for T in targets]
    r = iks.summarize([x[0] for x in results], [x[1] for x in results])
    r.update(name=name, solver=solver,
             iterations_mean=float(np.mean([x[2] for x in results])),
             restarts_mean=float(np.mean([x[3] for x in results])))
    return r


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("robots", nargs="*", default=list(iks.IK_ROBOTS))
    parser.add_argument("--targets", nargs="*", default=[],
                        help=".npz files written by ik_scenarios.save_targets (one a robot)")
    parser.add_argument("-n", type=int, default=iks.N_TARGETS)
    parser.add_argument("--seed", type=int, default=iks.SEED)
    parser.add_argument("--solver", default="daqp", choices=SOLVERS)
    parser.add_argument("--json", action="store_true", help="one JSON line per robot")
    for key, value in DEFAULTS.items():
        parser.add_argument("--" + key.replace("_", "-"), type=type(value), default=value)
    args = parser.parse_args(argv)
    if args.solver not in qpsolvers.available_solvers:
        sys.exit(f"{args.solver} is not installed")
    options = {key: getattr(args, key) for key in DEFAULTS}
    if args.targets:  # the robots are those of the files
        jobs = [iks.load_targets(path)[:2] for path in args.targets]
    else:
        jobs = [(name, iks.make_targets(name, args.n, args.seed)[0]) for name in args.robots]
    for name, poses in jobs:
        r = run(name, poses, args.solver, **options)
        if args.json:
            print(json.dumps(r), flush=True)
        else:
            print(f"pink+{args.solver} {name:7} {r['success_rate']:5.1f} % median "
                  f"{r['median_ms']:.3f} ms mean {r['mean_ms']:.3f} ms (successes: median "
                  f"{r['median_ms_success']:.3f} mean {r['mean_ms_success']:.3f}) iterations "
                  f"{r['iterations_mean']:.1f} restarts {r['restarts_mean']:.2f} n {r['n']}",
                  flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
