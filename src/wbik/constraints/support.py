"""The support polygon: the CoM's horizontal projection kept inside the active contacts.

The polygon is the convex hull, in the world's x-y plane, of the support points of the
contacts that hold (see ``Contact.support_points``), shrunk by ``margin``. With each edge as
``n_i . x <= b_i`` (n_i the outward unit normal), the CoM c stays inside when

    gap_i = b_i - margin - n_i . c_xy >= 0

As a velocity damper with ``gain`` k (1/s): the CoM may close on an edge at k times its gap,
so it slows down smoothly as it nears the edge, and never crosses it (a row that stops it
outright would jerk the whole body, and the contacts' drift with it):

    rows  n_i^T J_com,xy dq <= min(gap_i, k dt gap_i)   (gap_i < 0: the same, moving in)

Upper bounds only: the CoM may move anywhere inside. The polygon follows the contacts'
phases; it is rebuilt only when a contact starts or stops holding. The rows are relaxable:
a CoM that starts outside the shrunk polygon (or a phase whose polygon it has not reached)
is brought back in elastic mode, reported, rather than fail the tick.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from .. import kernel
from ..configuration import Configuration
from ..errors import WbikError
from ..qp import INF
from .contact import Contact

DEFAULT_MARGIN = 0.01  # m kept between the CoM's projection and the polygon's edges
DEFAULT_GAIN = 10.0  # 1/s: the CoM closes on an edge at most this times its gap per second
# m: the rows aim this far inside the shrunk polygon: the CoM's linearisation error over one
# tick (second order in the step, seen up to 4e-6 m on a humanoid's reach) must not carry it
# past the shrunk polygon
ROW_MARGIN = 1e-4


class SupportPolygon:
    """Inequality rows keeping the CoM over the hull of the active contacts' points."""

    kind = "inequality"
    relaxable = True

    def __init__(self, contacts: list[Contact], margin: float = DEFAULT_MARGIN,
                 gain: float = DEFAULT_GAIN, name: str = "support_polygon"):
        if not contacts:
            raise WbikError("a support polygon needs at least one contact")
        if not (np.isfinite(margin) and margin >= 0):
            raise WbikError(f"support polygon margin must be a finite distance >= 0 m, "
                            f"got {margin}")
        if not (np.isfinite(gain) and gain > 0):
            raise WbikError(f"support polygon gain must be > 0 (1/s), got {gain}")
        self.contacts, self.margin, self.name = list(contacts), float(margin), name
        self.gain = float(gain)
        _check_supports(self.contacts)
        self.labels: list[str] = []
        self._key = None
        self.normals, self.offsets = np.zeros((0, 2)), np.zeros(0)
        self.vertices = np.zeros((0, 2))
        self._rows, self._upper = np.zeros((0, contacts[0].robot.nv)), np.zeros(0)
        self._compiled = kernel.active()  # the rows from the compiled kernel

    def polygon(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(normals k x 2, offsets k, vertices in order) of the unshrunk polygon of the
        contacts holding now: n . x <= b inside. Empty when no contact holds."""
        key = tuple([c.version for c in self.contacts])
        if key != self._key:
            points = [c.support_points()[:, :2] for c in self.contacts]
            points = np.vstack(points) if points else np.zeros((0, 2))
            if len(points):
                try:
                    hull = ConvexHull(points)
                except QhullError:  # fewer than 3 distinct, non-collinear points
                    raise WbikError(
                        "the support polygon of the contacts holding now ("
                        + ", ".join(c.name for c in self.contacts if c.active)
                        + ") has no area: it needs three support points not on one line "
                        "(a surface contact, or three point contacts)") from None
                self.normals = np.ascontiguousarray(hull.equations[:, :2])
                self.offsets = -hull.equations[:, 2]
                self.vertices = points[hull.vertices]
            else:
                self.normals, self.offsets = np.zeros((0, 2)), np.zeros(0)
                self.vertices = np.zeros((0, 2))
            self.labels = [f"{self.name}/edge{k}" for k in range(len(self.offsets))]
            self._key = key
            k = len(self.offsets)
            self._bound = self.offsets - (self.margin + ROW_MARGIN)  # the shrunk polygon
            self._rows, self._lower = np.zeros((k, self._rows.shape[1])), np.full(k, -INF)
            self._upper = np.zeros(k)
        return self.normals, self.offsets, self.vertices

    def distance_inside(self, com_xy: np.ndarray) -> float:
        """How far the point is inside the unshrunk polygon (m; negative outside, NaN when
        no contact holds): the smallest distance to the lines of its edges."""
        normals, offsets, _ = self.polygon()
        if not len(offsets):
            return float("nan")
        return float(np.min(offsets - normals @ com_xy))

    def rows(self, conf: Configuration, dt: float):
        """(C, l, u): one row per edge of the polygon of the contacts holding now."""
        for c in self.contacts:  # a contact that just started holds its pose first
            c.sync(conf)
        normals = self.polygon()[0]
        J = conf.com_jacobian()  # (the CoM and its Jacobian, computed once per update)
        if self._compiled:  # the same in one call
            kernel.compiled.polygon_rows(conf.data, normals, self._bound,
                                         min(1.0, self.gain * dt), self._rows, self._upper)
        else:
            np.dot(normals, J[:2], out=self._rows)
            gap = self._bound - normals.dot(conf.com()[:2])
            np.multiply(min(1.0, self.gain * dt), gap, out=self._upper)
        return self._rows, self._lower, self._upper

    def keep_rows_in(self, C: np.ndarray, l: np.ndarray, u: np.ndarray) -> None:
        """Keep the current edges' rows in these buffers (views on a Stack's rows, which the
        compiled kernel writes each tick) until the edges change; they hold the rows now."""
        C[:], l[:], u[:] = self._rows, self._lower, self._upper
        self._rows, self._lower, self._upper = C, l, u

    def active_rows(self, dq: np.ndarray, tolerance: float = 1e-9) -> int:
        """How many of the last tick's rows the step dq holds at their bound."""
        if not len(self._upper):
            return 0
        return int(np.sum(self._rows @ dq >= self._upper - tolerance))


def _check_supports(contacts: list[Contact]) -> None:
    """Every time span of the phases either has no contact or support points that can span
    an area (a surface contact, or three point contacts): else a clear error now, not a
    degenerate polygon mid-run."""
    times = sorted({0.0} | {p.start for c in contacts for p in c.phases}
                   | {p.end for c in contacts for p in c.phases if p.end is not None})
    for t in times:
        probe = t + 1e-9 if t > 0 else 0.0  # a tick just after t
        holding = [c for c in contacts if any(p.covers(probe) for p in c.phases)]
        points = sum(len(c.points) for c in holding)
        if holding and points < 3:
            raise WbikError(
                f"at t = {t:g} s only {', '.join(c.name for c in holding)} hold: "
                f"{points} support point(s) span no polygon to keep the CoM over; give "
                "surface contacts, three point contacts, or no support polygon")
