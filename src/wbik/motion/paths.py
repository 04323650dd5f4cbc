"""Target trajectories over time: segments with a profile, waypoints, circles, figure-eights.

Every path answers ``sample(t) -> (value, velocity)`` for t in seconds from the start of the
run; after its end it holds its last value (cyclic paths repeat forever).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import WbikError
from .profiles import at, profile as get_profile


@dataclass
class Segment:
    """From ``start`` to ``goal`` in ``duration`` s along the space's straight path."""

    space: object
    start: object
    goal: object
    duration: float
    profile: str = "minimum_jerk"

    def __post_init__(self):
        if not self.duration > 0:
            raise WbikError(f"a motion duration must be > 0 s, got {self.duration}")
        self._mp = get_profile(self.profile)

    @property
    def end_time(self) -> float:
        return self.duration

    def sample(self, t: float):
        s, ds = at(self._mp, t, self.duration)
        return self.space.between(self.start, self.goal, s, ds)


class Waypoints:
    """Segments through waypoints [(goal, duration, profile)], from ``start``; cyclic paths
    return to the start and repeat."""

    def __init__(self, space, start, waypoints, cyclic: bool = False):
        if not waypoints:
            raise WbikError("a waypoint motion needs at least one waypoint")
        points = [start] + [goal for goal, _, _ in waypoints]
        self.segments = [Segment(space, a, b, d, p) for a, b, (_, d, p) in
                         zip(points[:-1], points[1:], waypoints)]
        if cyclic:
            self.segments.append(Segment(space, points[-1], start, waypoints[0][1],
                                         waypoints[0][2]))
        self.cyclic = cyclic
        self.starts = np.cumsum([0.0] + [seg.duration for seg in self.segments])

    @property
    def end_time(self) -> float:
        return math.inf if self.cyclic else float(self.starts[-1])

    def sample(self, t: float):
        if self.cyclic:
            t = math.fmod(max(t, 0.0), self.starts[-1])
        i = int(np.searchsorted(self.starts, t, side="right")) - 1
        i = min(max(i, 0), len(self.segments) - 1)
        return self.segments[i].sample(t - self.starts[i])


def _plane(normal) -> tuple[np.ndarray, np.ndarray]:
    """Two orthonormal axes u, v spanning the plane orthogonal to ``normal`` (u x v = n)."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(helper, n)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


class Curve:
    """A cyclic planar curve through the start point (world axes), for positions or poses.

    circle:       p(t) = c + r (cos(w t) u + sin(w t) v),  c = p0 - r u
    figure_eight: p(t) = p0 + r (sin(w t) u + sin(2 w t) / 2 v)
    with w = 2 pi / period; a pose keeps its start orientation. ``ramp`` seconds of
    minimum-jerk time warp start the motion from rest.
    """

    def __init__(self, kind: str, start, radius: float, period: float,
                 normal=(0.0, 0.0, 1.0), ramp: float = 0.0):
        if kind not in ("circle", "figure_eight"):
            raise WbikError(f"unknown curve {kind!r}: circle or figure_eight")
        if not (radius > 0 and period > 0 and ramp >= 0):
            raise WbikError("a curve needs radius > 0, period > 0 and ramp >= 0")
        if not np.linalg.norm(normal) > 0:
            raise WbikError("a curve's plane normal must not be zero")
        self.kind, self.radius, self.omega, self.ramp = kind, radius, 2 * math.pi / period, ramp
        self.u, self.v = _plane(normal)
        self.pose = start if isinstance(start, pin.SE3) else None
        self.p0 = np.array(start.translation if self.pose is not None else start, dtype=float)
        self.end_time = math.inf

    def _phase(self, t: float) -> tuple[float, float]:
        """Elapsed phase time and its rate: a minimum-jerk blend over the first ramp s."""
        if self.ramp <= 0 or t >= self.ramp:
            return t - 0.5 * self.ramp, 1.0
        s = t / self.ramp  # integral of the blend 10 s^3 - 15 s^4 + 6 s^5 of the rate
        return self.ramp * s**4 * (2.5 + s * (-3.0 + s)), s**3 * (10.0 + s * (-15.0 + 6.0 * s))

    def sample(self, t: float):
        tau, rate = self._phase(max(t, 0.0))
        a, w, r = self.omega * tau, self.omega * rate, self.radius
        if self.kind == "circle":
            p = self.p0 + r * ((math.cos(a) - 1.0) * self.u + math.sin(a) * self.v)
            dp = r * w * (-math.sin(a) * self.u + math.cos(a) * self.v)
        else:
            p = self.p0 + r * (math.sin(a) * self.u + 0.5 * math.sin(2 * a) * self.v)
            dp = r * w * (math.cos(a) * self.u + math.cos(2 * a) * self.v)
        if self.pose is None:
            return p, dp
        return pin.SE3(self.pose.rotation, p), np.concatenate([dp, np.zeros(3)])
