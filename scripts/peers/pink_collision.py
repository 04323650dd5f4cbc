"""Pink side of the collision tick benchmark (scenarios in collision_scenarios.py).

Pink's collision handling is ``pink.barriers.SelfCollisionBarrier``: one barrier row
d_dot >= -gain (d - d_min) per pair of ``configuration.collision_model`` (or only the
``n_collision_pairs`` closest), distances from ``pin.computeDistances`` over every pair in
``Configuration.update`` (no broad phase). Pink (4.x) has no obstacle barrier as such
(``PositionBarrier`` bounds a frame's position in a box, ``BodySphericalBarrier`` keeps two
frames' origins apart); but a world-fixed obstacle added to the geometry model on joint 0 is
just another pair for SelfCollisionBarrier (its joint Jacobian is zero), so the panda
scenario uses the same barrier over the same robot/obstacle pairs as wbik.

The pairs are given by name (``a/b``) by the caller, so that both sides watch the same ones.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
from pink import Configuration, solve_ik
from pink.barriers import SelfCollisionBarrier
from pink.exceptions import PinkError
from pink.limits import ConfigurationLimit, VelocityLimit
from pink.tasks import ComTask, FrameTask, PostureTask

_SCRIPTS = str(Path(__file__).resolve().parents[1])
if _SCRIPTS not in sys.path:
    sys.path.insert(0, _SCRIPTS)
import collision_scenarios as cs  # noqa: E402


class PinkCollisionTick:
    """A collision scenario in Pink, stepped one tick at a time.

    n_closest: barrier over the n closest pairs only (None: all the given pairs).
    """

    def __init__(self, scenario_name: str, pair_names, n_closest: int | None = None,
                 solver: str = "daqp", collisions: bool = True):
        self.scenario = sc = cs.SCENARIOS[scenario_name]
        self.dt, self.solver = sc.dt, solver
        self.model, geometry, self.q_start = cs.load_model(sc)
        self.barriers = []
        if collisions:
            cs.add_pairs_by_name(geometry, pair_names)
            n = len(pair_names) if n_closest is None else min(n_closest, len(pair_names))
            self.barriers = [SelfCollisionBarrier(n, gain=cs.PINK_BARRIER_GAIN,
                                                  d_min=cs.SAFETY_DISTANCE)]
            self.configuration = Configuration(self.model, self.model.createData(),
                                               self.q_start, collision_model=geometry)
        else:
            self.configuration = Configuration(self.model, self.model.createData(),
                                               self.q_start)
        cost = np.sqrt
        self.hands = [(FrameTask(h.frame, cost(h.position_weight), cost(h.orientation_weight),
                                 gain=h.gain), h) for h in sc.hands]
        tasks = [t for t, _ in self.hands]
        tasks += [FrameTask(f, cost(sc.foot_weight), cost(sc.foot_weight)) for f in sc.feet]
        if sc.com_weight:
            tasks.append(ComTask(cost(sc.com_weight)))
        tasks.append(PostureTask(cost(sc.posture_weight)))
        self.tasks = tasks
        self.frame_ids = [self.model.getFrameId(h.frame) for h in sc.hands]
        self.limits = [ConfigurationLimit(self.model), VelocityLimit(self.model)]
        self.failures = 0
        self.reset()

    @property
    def q(self) -> np.ndarray:
        return self.configuration.q

    def reset(self) -> None:
        self.configuration.update(self.q_start)
        for task in self.tasks:
            task.set_target_from_configuration(self.configuration)
        self.start = [t.transform_target_to_world.copy() for t, _ in self.hands]

    def tick(self, k: int) -> None:
        """Run tick k: the hands' targets, solve, integrate (and update)."""
        t = k * self.dt
        self.targets = []
        for (task, hand), pose0 in zip(self.hands, self.start):
            p = cs.hand_target(pose0.translation, hand, t)
            task.set_target(pin.SE3(pose0.rotation, p))
            self.targets.append(p)
        conf = self.configuration
        try:
            v = solve_ik(conf, self.tasks, self.dt, solver=self.solver, limits=self.limits,
                         barriers=self.barriers)
        except (PinkError, ValueError):  # no solution: hold still this tick
            self.failures += 1
            v = np.zeros(self.model.nv)
        conf.update(pin.integrate(self.model, conf.q, v * self.dt))

    def error(self) -> float:
        """The mean position error (m) of the hands after the last tick."""
        oMf = self.configuration.data.oMf
        return float(sum(np.linalg.norm(oMf[i].translation - p)
                         for i, p in zip(self.frame_ids, self.targets))) / len(self.targets)
