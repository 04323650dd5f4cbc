"""Where target values live, and how to move between two of them along a straight path.

Vectors (positions, a CoM) move on a line; poses move on the product R^3 x SO(3): the
position on a straight line, the rotation along the shortest arc (never Euler angles);
joint configurations move on the robot's configuration manifold (pin.interpolate).
Each space gives the point at fraction s and the velocity for ds/dt.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


class VectorSpace:
    """R^n: velocity in the same coordinates (m/s for a position)."""

    def between(self, a, b, s, ds):
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        return a + s * (b - a), ds * (b - a)

    def copy(self, value):
        return np.array(value, dtype=float)


class PoseSpace:
    """R^3 x SO(3). The velocity is (linear, angular), both in world axes (m/s, rad/s)."""

    def between(self, a: pin.SE3, b: pin.SE3, s, ds):
        w = pin.log3(a.rotation.T @ b.rotation)  # the arc, in a's axes
        rotation = a.rotation @ pin.exp3(s * w)
        pose = pin.SE3(rotation, a.translation + s * (b.translation - a.translation))
        velocity = np.concatenate([ds * (b.translation - a.translation), ds * (a.rotation @ w)])
        return pose, velocity

    def copy(self, value):
        return value.copy()


class JointSpace:
    """The configuration manifold; the velocity is a tangent vector (length nv)."""

    def __init__(self, model: pin.Model):
        self.model = model

    def between(self, a, b, s, ds):
        return pin.interpolate(self.model, a, b, s), ds * pin.difference(self.model, a, b)

    def copy(self, value):
        return np.array(value, dtype=float)
