"""Pink side of the per-tick benchmark ("Tick scenarios" in BENCHMARKS.md).

One tick: move the targets to time t = k DT, build and solve Pink's QP, integrate, update the
configuration (forward kinematics, Jacobians, frame placements), measure the tracking error.

    .venv/bin/python scripts/peers/pink_tick.py            # all scenarios, all solvers
    .venv/bin/python scripts/peers/pink_tick.py talos daqp # a subset
"""

from __future__ import annotations

import sys
from pathlib import Path

import example_robot_data
import numpy as np
import pinocchio as pin
import qpsolvers
from pink import Configuration, solve_ik
from pink.limits import ConfigurationLimit, VelocityLimit
from pink.tasks import ComTask, FrameTask, PostureTask

_SCRIPTS = str(Path(__file__).resolve().parents[1])
if _SCRIPTS not in sys.path:
    sys.path.insert(0, _SCRIPTS)
import tick_scenarios as ts  # noqa: E402

SOLVERS = ("daqp", "proxqp", "quadprog")
# proxqp's default tolerance lets a joint creep ~5e-6 rad past a limit it sits on (TALOS
# grippers), which trips Pink's check_limits (tol 1e-6) on the next tick: tighten it (1e-7
# is enough; 1e-8 or tighter doubles the tick time).
SOLVER_OPTIONS = {"proxqp": {"eps_abs": 1e-7}}


def load_scenario_model(scenario: ts.Scenario) -> tuple[pin.Model, np.ndarray]:
    """The scenario's model (locked joints removed) and its start configuration.

    The free flyer's position "limits" set by example-robot-data (+-1) are cleared (+-inf):
    a floating base has no configuration limit.
    """
    robot = example_robot_data.load(scenario.robot)
    model, q = robot.model, ts.start_configuration(scenario, robot.model, robot.q0)
    if scenario.locked_joints:
        full = model
        locked = [full.getJointId(name) for name in scenario.locked_joints]
        model = pin.buildReducedModel(full, locked, q)
        q = np.concatenate(
            [
                q[full.idx_qs[full.getJointId(name)] :][: model.nqs[j]]
                for j, name in enumerate(model.names)
                if j > 0
            ]
        )
    if model.joints[1].shortname() == "JointModelFreeFlyer":
        model.lowerPositionLimit[:7] = -np.inf
        model.upperPositionLimit[:7] = np.inf
    return model, q


class PinkTick:
    """A scenario set up in Pink, stepped one tick at a time."""

    def __init__(self, scenario_name: str, solver: str = "daqp"):
        self.scenario = sc = ts.SCENARIOS[scenario_name]
        if sc.contacts:
            raise ValueError(f"{scenario_name}: Pink has no hard contacts (equality "
                             "constraints); its feet would be weighted tasks, as in the baseline")
        self.solver = solver
        self.solver_options = SOLVER_OPTIONS.get(solver, {})
        self.model, self.q_start = load_scenario_model(sc)
        self.data = self.model.createData()
        self.configuration = Configuration(self.model, self.data, self.q_start)

        self.moving = [(FrameTask(frame, ts.HAND_COST, ts.HAND_COST), sign)
                       for frame, sign in sc.moving]
        self.feet = [FrameTask(frame, ts.FOOT_COST, ts.FOOT_COST) for frame in sc.fixed]
        self.com = [ComTask(ts.COM_COST)] if sc.com else []
        self.posture = PostureTask(ts.POSTURE_COST)
        self.tasks = [task for task, _ in self.moving] + self.feet + self.com + [self.posture]
        self.frame_ids = [self.model.getFrameId(task.frame) for task, _ in self.moving]

        self.limits = [ConfigurationLimit(self.model)]
        if sc.velocity_limits:
            self.limits.append(VelocityLimit(self.model))
        assert all(i >= 6 for i in self.limits[0].indices) or self.model.nq == self.model.nv
        self.reset()

    def reset(self) -> None:
        """Back to the start configuration, time 0, all targets at their start value."""
        self.configuration.update(self.q_start)
        for task in self.tasks:
            task.set_target_from_configuration(self.configuration)
        self.start_poses = [task.transform_target_to_world.copy() for task, _ in self.moving]

    def tick(self, k: int) -> None:
        """Run tick k: the moving frames' targets, solve, integrate (and update)."""
        t = k * ts.DT
        self.targets = []
        for (task, sign), pose0 in zip(self.moving, self.start_poses):
            target = ts.moving_target(pose0.translation, sign, t)
            task.set_target(pin.SE3(pose0.rotation, target))
            self.targets.append(target)
        conf = self.configuration
        v = solve_ik(
            conf, self.tasks, ts.DT, solver=self.solver, limits=self.limits, **self.solver_options
        )
        conf.update(pin.integrate(self.model, conf.q, v * ts.DT))

    def error(self) -> float:
        """The mean position error (m) of the moving frames after the last tick."""
        oMf = self.configuration.data.oMf
        return ts.mean_distance([oMf[i].translation for i in self.frame_ids], self.targets)


def run(
    scenario_name: str,
    solver: str,
    ticks: int = ts.TIMED_TICKS,
    warmup: int = ts.WARMUP_TICKS,
) -> dict:
    """Time `ticks` ticks after `warmup` untimed ones: median / p99 (us), error mean / max (mm)."""
    bench = PinkTick(scenario_name, solver)
    times, errors = ts.time_ticks(bench, ticks, warmup)
    return {
        "median_us": 1e6 * float(np.median(times)),
        "p99_us": 1e6 * float(np.percentile(times, 99)),
        "err_mean_mm": 1e3 * float(errors.mean()),
        "err_max_mm": 1e3 * float(errors.max()),
    }


def main(argv: list[str]) -> None:
    """Print the figures for the scenarios / solvers given (default: all of them)."""
    scenarios = [a for a in argv if a in ts.SCENARIOS] or [
        n for n, sc in ts.SCENARIOS.items() if not sc.contacts]
    solvers = [a for a in argv if a in SOLVERS] or list(SOLVERS)
    print(f"{'scenario':8} {'solver':9} {'median us':>9} {'p99 us':>8}", end=" ")
    print(f"{'err mean mm':>11} {'max mm':>8}")
    for name in scenarios:
        for solver in solvers:
            if solver not in qpsolvers.available_solvers:
                print(f"{name:8} {solver:9} (not installed, skipped)")
                continue
            r = run(name, solver)
            print(
                f"{name:8} {solver:9} {r['median_us']:9.0f} {r['p99_us']:8.0f} "
                f"{r['err_mean_mm']:11.4f} {r['err_max_mm']:8.4f}",
                flush=True,
            )


if __name__ == "__main__":
    main(sys.argv[1:])
