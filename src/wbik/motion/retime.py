"""Time parametrisation of a finished joint trajectory under velocity and acceleration
limits (TOPP-RA), so that a written trajectory is executable on a real robot."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import WbikError
from ..robot import Robot


PATH_KNOTS = 150
GRID_POINTS = 1000


@dataclass
class Retimed:
    times: np.ndarray
    q: np.ndarray  # one row per time
    duration: float
    velocity_limit: np.ndarray  # rad/s or m/s per velocity coordinate (inf: none)
    acceleration_limit: float  # rad/s^2 or m/s^2, every joint


def retime(robot: Robot, qs: np.ndarray, dt: float, acceleration_limit: float,
           velocity_scale: float = 1.0) -> Retimed:
    """Re-time the path through ``qs`` as fast as the URDF velocity limits (times
    ``velocity_scale``) and ``acceleration_limit`` allow, sampled every dt.

    The path is parametrised in tangent coordinates x = q (-) q_0 (so floating bases and
    continuous joints are handled); a floating base gets no limits.
    """
    import toppra
    import toppra.algorithm as algorithm
    import toppra.constraint as constraint

    if not acceleration_limit > 0 or not velocity_scale > 0:
        raise WbikError("retiming needs an acceleration limit > 0 and a velocity scale > 0")
    model = robot.model
    qs = np.asarray(qs, dtype=float)
    x = np.array([pin.difference(model, qs[0], q) for q in qs])
    keep = np.concatenate([[True], np.linalg.norm(np.diff(x, axis=0), axis=1) > 1e-12])
    x = x[keep]
    vel = np.where(np.isfinite(robot.velocity_limit), robot.velocity_limit * velocity_scale,
                   1e3)
    if len(x) < 2:  # the robot did not move
        return Retimed(np.zeros(1), qs[:1], 0.0, robot.velocity_limit * velocity_scale,
                       acceleration_limit)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(x, axis=0), axis=1))])
    s /= s[-1]
    # Resample evenly in arc length: the spline through the ticks' samples (dense where the
    # robot slowed down) would wiggle; even knots keep it close to the travelled path.
    knots = np.linspace(0.0, 1.0, min(len(s), PATH_KNOTS))
    path = toppra.SplineInterpolator(knots, np.stack([np.interp(knots, s, xi) for xi in x.T],
                                                     axis=1))
    acc = np.full(model.nv, float(acceleration_limit))
    gridpoints = np.linspace(0.0, 1.0, GRID_POINTS)  # where the limits are enforced
    problem = algorithm.TOPPRA(
        [constraint.JointVelocityConstraint(np.stack([-vel, vel], axis=1)),
         constraint.JointAccelerationConstraint(np.stack([-acc, acc], axis=1))],
        path, gridpoints=gridpoints, parametrizer="ParametrizeConstAccel")
    trajectory = problem.compute_trajectory()
    if trajectory is None:
        raise WbikError("the trajectory could not be time-parametrised under these limits")
    duration = float(trajectory.duration)
    times = np.linspace(0.0, duration, int(np.ceil(duration / dt)) + 1)  # steps <= dt
    q = np.array([pin.integrate(model, qs[0], xi) for xi in trajectory(times)])
    return Retimed(times, q, duration, vel, float(acceleration_limit))
