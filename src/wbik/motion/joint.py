"""Joint-space interpolation (the seeds): optimise a final q_T for the task targets, then
move q_0 -> q_T along the configuration manifold with a motion profile."""

from __future__ import annotations

from ..errors import WbikError
from ..ik import IKResult, IKSolver
from ..robot import Robot
from ..tasks import Task
from .paths import Segment
from .spaces import JointSpace


def plan_joint_motion(robot: Robot, tasks: list[Task], q0, duration: float,
                      profile: str = "minimum_jerk", time_budget: float = 0.5
                      ) -> tuple[Segment, IKResult]:
    """The straight joint path from q0 to an IK solution of the tasks' targets.

    q_T is searched from q0 first, so it is a nearby solution: the seeds' step metric
    ||q_T - q0||_{W/T} enters as the Levenberg-Marquardt damping of that first descent
    rather than as a cost (which would keep the targets from being met exactly).
    """
    targets = [t for t in tasks if t.selection is None]
    if not targets:
        raise WbikError("joint interpolation needs at least one task with a target")
    result = IKSolver(robot, targets, time_budget=time_budget).solve(q0)
    return Segment(JointSpace(robot.model), q0.copy(), result.q, duration, profile), result
