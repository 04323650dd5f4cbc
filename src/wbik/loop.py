"""The control loop: each tick solve for the step, integrate it, and record what happened."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .configuration import Configuration
from .constraints import CollisionAvoidance, Contact, SupportPolygon
from .tasks.base import Task

SLACK_TOLERANCE = 1e-8  # a level that moved a higher level's rows by more than this


def conditioning(task: Task, conf: Configuration) -> tuple[float, float]:
    """Smallest singular value of the task's Jacobian and sqrt(det(J J^T)).

    From the eigenvalues of the small J J^T (dim x dim): a few times cheaper than the SVD of
    the wide J, and accurate enough to flag a singularity (down to ~1e-8 of the largest).
    """
    J = task.evaluate(conf)[1]
    squares = np.maximum(np.linalg.eigvalsh(J @ J.T), 0.0)
    return float(np.sqrt(squares[0])), float(np.sqrt(np.prod(squares)))


@dataclass
class CollisionLog:
    """Per recorded q (the start included): the smallest distance over the pairs within the
    influence distance (NaN when none is) and its pair; per tick: the collision rows the
    step held at their bound."""

    pairs: int
    safety_distance: float
    influence_distance: float
    min_distance: list[float] = field(default_factory=list)
    min_pair: list[str] = field(default_factory=list)
    active_rows: list[int] = field(default_factory=list)
    step_fractions: list[float] = field(default_factory=list)  # 1: the full step was taken
    near: list[list[str]] = field(default_factory=list)  # per q: pairs within d_i
    # per q: each obstacle's placement in the world (4x4), for the viewer
    obstacles: dict[str, list[np.ndarray]] = field(default_factory=dict)

    def record(self, scene, conf: Configuration) -> None:
        D = scene.distances(conf)
        self.near.append([scene.pair_names[k] for k in D.pair])
        for obstacle, index in scene.obstacle_geometries():
            self.obstacles.setdefault(obstacle.name, []).append(
                scene.geometry_data.oMg[index].homogeneous.copy())
        k = int(np.argmin(D.d)) if len(D) else -1
        self.min_distance.append(float(D.d[k]) if k >= 0 else float("nan"))
        self.min_pair.append(scene.pair_names[D.pair[k]] if k >= 0 else "")

    def summary(self, dt: float, relaxed: list[dict[str, float]]) -> dict:
        d = np.array(self.min_distance)
        known = np.flatnonzero(~np.isnan(d))
        at = int(known[np.argmin(d[known])]) if len(known) else None
        return {
            "pairs": self.pairs,
            "safety_distance": self.safety_distance,
            "influence_distance": self.influence_distance,
            # over the run's q (the start included; tick 0 is the start); None: no pair ever
            # came within the influence distance
            "min_distance": None if at is None else float(d[at]),
            "min_pair": None if at is None else self.min_pair[at],
            "min_tick": at,
            "min_time": None if at is None else at * dt,
            "ticks_active": sum(n > 0 for n in self.active_rows),
            "ticks_shortened": sum(f < 1 for f in self.step_fractions),
            "ticks_relaxed": sum(bool(r) for r in relaxed),
            "max_relaxation": max((v for r in relaxed for v in r.values()), default=0.0),
        }


@dataclass
class BalanceLog:
    """Contacts and the support polygon over a run. Per recorded q (the start included):
    the CoM, each contact's error to its held pose (NaN while it does not hold) and held
    pose (4x4, None while off), the polygon's vertices (world x-y; empty when no contact
    holds) and how far the CoM's projection is inside it (m, to the unshrunk polygon's
    edges); per tick: the polygon rows the step held at their bound."""

    contacts: dict[str, str]  # name -> type
    margin: float | None  # the polygon's margin (None: no support polygon)
    com: list[np.ndarray] = field(default_factory=list)
    position_error: dict[str, list[float]] = field(default_factory=dict)
    orientation_error: dict[str, list[float]] = field(default_factory=dict)
    poses: dict[str, list[np.ndarray | None]] = field(default_factory=dict)
    polygon: list[np.ndarray] = field(default_factory=list)
    distance_inside: list[float] = field(default_factory=list)
    active_rows: list[int] = field(default_factory=list)

    def record(self, contacts, polygon, conf: Configuration) -> None:
        self.com.append(conf.com().copy())
        for c in contacts:
            errors = c.errors(conf)
            holding = c.active and c.pose is not None
            self.position_error.setdefault(c.name, []).append(
                errors["position_error"] if holding else float("nan"))
            self.orientation_error.setdefault(c.name, []).append(
                errors["orientation_error"] if holding else float("nan"))
            self.poses.setdefault(c.name, []).append(c.pose.homogeneous.copy() if holding
                                                     else None)
        if polygon is not None:
            self.polygon.append(polygon.polygon()[2].copy())
            self.distance_inside.append(polygon.distance_inside(conf.com()[:2]))

    def summary(self, dt: float) -> dict:
        contacts = {}
        for name, kind in self.contacts.items():
            p, r = np.array(self.position_error[name]), np.array(self.orientation_error[name])
            held = ~np.isnan(p)
            contacts[name] = {
                "type": kind, "ticks_holding": int(np.sum(held[1:])),
                # over the q at which the contact held (m, rad)
                "max_position_error": float(np.max(p[held])) if held.any() else None,
                "max_orientation_error": float(np.max(r[held])) if held.any() else None}
        out = {"contacts": contacts, "support_polygon": None}
        if self.margin is not None:
            d = np.array(self.distance_inside)
            known = np.flatnonzero(~np.isnan(d))
            at = int(known[np.argmin(d[known])]) if len(known) else None
            active = [k + 1 for k, n in enumerate(self.active_rows) if n > 0]
            out["support_polygon"] = {
                "margin": self.margin,
                # the smallest distance of the CoM's projection to the (unshrunk) polygon's
                # edges over the run's q, the start included (>= margin while it holds)
                "min_distance_to_edges": None if at is None else float(d[at]),
                "min_tick": at, "min_time": None if at is None else at * dt,
                "ticks_active": len(active), "active_ticks": _spans(active)}
        return out


def _spans(ticks: list[int]) -> list[list[int]]:
    """Sorted tick numbers as [first, last] runs of consecutive ticks."""
    spans = []
    for k in ticks:
        if spans and k == spans[-1][1] + 1:
            spans[-1][1] = k
        else:
            spans.append([k, k])
    return spans


@dataclass
class RunRecord:
    """What a run did: time, q per tick, each task's error norms, solve times, violations."""

    robot: str
    nq: int
    nv: int
    dt: float
    times: list[float] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)  # q[0] is the start
    errors: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    solve_times: list[float] = field(default_factory=list)  # s per tick: report.solve_time
    violations: list[float] = field(default_factory=list)  # past any position limit, per q
    failures: int = 0
    # conditioning of each task's Jacobian over the run: smallest singular value, and the
    # manipulability sqrt(det(J J^T)) (0 when J has fewer independent columns than rows)
    singular: dict[str, list[float]] = field(default_factory=dict)
    manipulability: dict[str, list[float]] = field(default_factory=dict)
    levels: list[dict] = field(default_factory=list)  # per tick: per level residual, slack
    relaxed: list[dict[str, float]] = field(default_factory=list)  # per tick: row -> amount
    # collisions (None when no pair is watched): the scene's distances at each recorded q
    collision: CollisionLog | None = None
    # contacts and the support polygon (None when the stack has no contact)
    balance: BalanceLog | None = None

    @property
    def ticks(self) -> int:
        return len(self.times)

    def summary(self) -> dict:
        """The run as plain numbers (the ``--summary`` JSON)."""
        us = np.array(self.solve_times) * 1e6 if self.solve_times else np.zeros(1)
        tasks = {}
        for name, metrics in self.errors.items():
            entry = {}
            for metric, values in metrics.items():
                key = "" if metric == "error" else metric.removesuffix("error")
                entry[f"final_{key}error"] = values[-1]
                entry[f"max_{key}error"] = max(values)
            if self.singular.get(name):
                entry["min_singular_value"] = min(self.singular[name])
                entry["min_manipulability"] = min(self.manipulability[name])
            tasks[name] = entry
        levels = []
        for k, first in enumerate(self.levels[0] if self.levels else []):
            residuals = [tick[k]["residual"] for tick in self.levels]
            slacks = [tick[k]["slack"] for tick in self.levels]
            relaxed = [tick[k].get("relaxed", {}) for tick in self.levels]
            levels.append({"priority": first["priority"], "final_residual": residuals[-1],
                           "max_residual": max(residuals), "max_slack": max(slacks),
                           "ticks_with_slack": sum(s > SLACK_TOLERANCE for s in slacks),
                           "ticks_relaxed": sum(bool(r) for r in relaxed)})
        return {
            "robot": self.robot,
            "nq": self.nq,
            "nv": self.nv,
            "dt": self.dt,
            "ticks": self.ticks,
            "duration": self.ticks * self.dt,
            "tasks": tasks,
            "limits": {
                "max_violation": max(self.violations[1:], default=0.0),
                "initial_violation": self.violations[0] if self.violations else 0.0,
            },
            "solve_time_us": {"median": float(np.median(us)),
                              "p99": float(np.percentile(us, 99)),
                              "max": float(np.max(us))},
            "solver_failures": self.failures,
            "levels": levels,
            "ticks_with_slack": sum(any(lv["slack"] > SLACK_TOLERANCE for lv in tick)
                                    for tick in self.levels),
            # constraint rows that could not all hold: per tick, each row's violation
            "ticks_relaxed": sum(bool(r) for r in self.relaxed),
            "relaxed": [{"tick": k + 1, "time": (k + 1) * self.dt, "rows": r}
                        for k, r in enumerate(self.relaxed) if r],
            "collision": None if self.collision is None else
            self.collision.summary(self.dt, self.relaxed),
            **(self.balance.summary(self.dt) if self.balance is not None else
               {"contacts": None, "support_polygon": None}),
        }


def run(solver, conf: Configuration, dt: float, duration: float,
        on_tick: Callable[[float, Configuration], None] | None = None,
        progress: Callable[[int, int], None] | None = None,
        monitors: list[Task] = (), scene=None) -> RunRecord:
    """Tick for ``duration`` seconds: ``on_tick(t, conf)`` may move targets before each solve.

    ``solver`` is any of wbik.solvers (weighted, hierarchical, classical). Recorded after each
    tick (what the tick achieved): every task's error (and each monitor's: tasks reported but
    not solved for), its Jacobian's conditioning, and the solver's per-level residuals and
    slack, the constraint rows it had to relax, (with a collision ``scene``, by default
    the one of the stack's collision constraint) the smallest pair distance, and the stack's
    contacts and support polygon. Constraints that follow a schedule (contacts' phases) are
    set to each tick's time before its solve, like the targets.
    """
    robot = conf.robot
    ticks = max(1, int(round(duration / dt)))
    rec = RunRecord(robot.name, robot.nq, robot.nv, dt)
    rec.q.append(conf.q.copy())
    rec.violations.append(robot.limit_violation(conf.q))
    tasks = [*solver.stack.tasks, *monitors]  # monitors: reported, not solved for
    rec.errors = {t.name: {k: [] for k in t.errors(conf)} for t in tasks}
    dense = [t for t in tasks if t.selection is None]  # identity selections: all s = 1
    rec.singular = {t.name: [] for t in dense}
    rec.manipulability = {t.name: [] for t in dense}
    constraints = solver.stack.constraints
    avoidance = [c for c in constraints if isinstance(c, CollisionAvoidance)]
    scheduled = [c for c in constraints if hasattr(c, "update")]
    contacts = [c for c in constraints if isinstance(c, Contact)]
    polygon = next((c for c in constraints if isinstance(c, SupportPolygon)), None)
    if contacts:
        rec.balance = BalanceLog({c.name: c.type for c in contacts},
                                 None if polygon is None else polygon.margin)
        for c in contacts:
            c.sync(conf)  # a contact that holds from the start holds the start's pose
        rec.balance.record(contacts, polygon, conf)
    if scene is None and avoidance:
        scene = avoidance[0].scene
    if scene is not None:
        rec.collision = CollisionLog(len(scene.pairs), scene.safety_distance,
                                     scene.influence_distance)
        rec.collision.record(scene, conf)
    for k in range(1, ticks + 1):
        t = k * dt
        if on_tick is not None:
            on_tick(t, conf)
        for c in scheduled:
            c.update(t)
        dq = solver.step(conf, dt)  # (solve, then conf.integrate(dq))
        rec.solve_times.append(solver.report.solve_time)
        rec.relaxed.append(dict(solver.report.relaxed))
        if rec.collision is not None:
            rec.collision.active_rows.append(sum(c.active_rows(dq) for c in avoidance))
            rec.collision.step_fractions.append(solver.report.step_fraction)
        if polygon is not None:
            rec.balance.active_rows.append(polygon.active_rows(dq))
        rec.times.append(t)
        rec.q.append(conf.q.copy())
        rec.violations.append(robot.limit_violation(conf.q))
        for task in tasks:
            for metric, value in task.errors(conf).items():
                rec.errors[task.name][metric].append(value)
        for task in dense:
            smallest, manipulability = conditioning(task, conf)
            rec.singular[task.name].append(smallest)
            rec.manipulability[task.name].append(manipulability)
        if rec.collision is not None:
            rec.collision.record(scene, conf)  # (cached: the next tick's rows reuse it)
        if rec.balance is not None:
            rec.balance.record(contacts, polygon, conf)
        rec.levels.append([{"priority": lv.priority, "residual": lv.residual, "slack": lv.slack,
                            "relaxed": lv.relaxed} for lv in solver.levels()])
        if progress is not None:
            progress(k, ticks)
    rec.failures = solver.failures
    return rec


def run_setup(setup, progress: Callable[[int, int], None] | None = None) -> RunRecord:
    """Run a Setup built from a task-stack file: its motions move the targets each tick."""
    return run(setup.solver, setup.configuration, setup.dt, setup.duration,
               on_tick=setup.on_tick, progress=progress, monitors=setup.monitors,
               scene=setup.scene)
