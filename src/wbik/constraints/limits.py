"""Joint position and velocity limits, as bounds on the step dq (one tick of length dt).

Both are boxes lb <= dq <= ub on the velocity coordinates. Velocity limits are physical and
always hold; the position box is clipped into them. So a joint that starts outside its range
is not an infeasible QP: its bounds then only allow steps back toward the range, as fast as
its velocity limit permits.
"""

from __future__ import annotations

import numpy as np

from ..configuration import Configuration
from ..errors import WbikError, number
from ..robot import Robot


class VelocityLimit:
    """|dq_i| <= scale * v_max,i * dt for every joint with a velocity limit.

    A "rate" constraint does not depend on q: the stack evaluates it once per dt.
    """

    kind = "rate"

    def __init__(self, robot: Robot, scale: float = 1.0):
        scale = number(scale, "velocity limit scale", low=0.0, low_open=True)
        self.name = "velocity_limits"
        self.limit = scale * robot.velocity_limit

    def bound(self, conf: Configuration, dt: float, lb: np.ndarray, ub: np.ndarray) -> None:
        """Intersect [lb, ub] with this box, in place."""
        np.maximum(lb, -self.limit * dt, out=lb)
        np.minimum(ub, self.limit * dt, out=ub)


class ConfigurationLimit:
    """q_low + margin <= q (+) dq <= q_high - margin for the joints with position limits."""

    kind = "position"

    def __init__(self, robot: Robot, margin: float = 0.0):
        margin = number(margin, "joint limit margin", low=0.0)
        if np.any(2 * margin >= robot.upper - robot.lower):
            raise WbikError(f"joint limit margin {margin} must be >= 0 and leave a range")
        self.name = "joint_limits"
        self.v_idx = robot.limited_v_index
        self.q_idx = robot.limited_q_index
        self.lower = robot.lower + margin
        self.upper = robot.upper - margin
        self._limits = np.vstack([self.lower, self.upper])  # rows: lower, upper
        self._box = np.zeros_like(self._limits)

    def bound(self, conf: Configuration, dt: float, lb: np.ndarray, ub: np.ndarray) -> None:
        """Clip the position box into the current [lb, ub] (the rate limits), in place."""
        v, box = self.v_idx, self._box
        np.subtract(self._limits, conf.q[self.q_idx], out=box)  # [lower - q; upper - q]
        # clip both rows into [lb, ub] with in-place ufuncs (np.clip costs more on small arrays)
        np.minimum(np.maximum(box, lb[v], out=box), ub[v], out=box)
        lb[v] = box[0]
        ub[v] = box[1]
