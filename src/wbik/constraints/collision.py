"""Collision avoidance as a hard constraint: a velocity damper on every pair within range.

For each pair within the influence distance d_i (signed distance d, safety distance d_s):

    d_dot >= -gain * (d - d_s) / (d_i - d_s)          (gain in m/s)

so a pair at d_i may close at ``gain`` m/s, ever slower as it nears d_s, and never crosses
it (a pair already inside d_s must move out at the same rate).

A row is the distance's linearisation at the closest features. Between convex hulls (and
meshes) the distance is only piecewise smooth: when two hulls slide along each other the
closest features change within a tick and the distance can fall a few millimetres below
what the row predicts. So the rows aim ``ROW_MARGIN`` outside d_s: the damper above is
applied with the aim in place of d_s. On the step of one tick of length dt, with the
distance's Jacobian (``CollisionScene``: n . (J_b(p_b) - J_a(p_a))):

    rows @ dq >= -dt * gain * (d - aim) / (d_i - aim) + dt * approach

where ``approach`` is how fast a moving obstacle closes the pair by itself. A pair that the
linearisation error has carried below the aim is pushed back out to it: were it only held
where it is, a step that closes it to second order (sliding along a curved contact) would
fail the check below at every fraction and hold the robot still. A pair nearer than the aim
at the robot's default posture aims at that distance instead (``aims``). When the rows
cannot all hold, the solvers first drop the push (``firm_lower``: a pair between d_s and
the aim may then only not close); when even that fails (a start inside d_s, a row fighting
a velocity limit) they relax the firm rows in elastic mode and report it, rather than fail
the tick.

After the solve the pairs inside d_s, and any pair the step may carry below d_s (by how far
its geometries move, however far it starts: a long step can cross the influence distance
and d_s within one tick, with no row to stop it), are checked at the end of the step, which
is shortened (``limit_step``) if one would end inside d_s.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .. import kernel
from ..collision.scene import CollisionScene
from ..configuration import Configuration
from ..errors import WbikError
from ..qp import INF

DEFAULT_GAIN = 1.0  # m/s: the closing speed allowed at the influence distance
ROW_MARGIN = 0.002  # m: the rows aim this far outside d_s, room for their linearisation error
STEP_TOLERANCE = 2e-4  # m a checked pair may end below d_s (solver and GJK tolerances)
SHORTER_STEPS = 6  # halvings of a shortened step that still fails before none is taken


def damper_lower(d: np.ndarray, approach: np.ndarray, dt: float, gain: float,
                 aim: np.ndarray, influence: float) -> np.ndarray:
    """The rows' lower bounds (m, over one tick of dt s) for pairs at distances d (m) that
    moving obstacles close at ``approach`` (m/s), each with its aim (m): the damper toward
    the aim, so a pair above it may close, ever slower, and a pair below it (inside d_s at
    the start, after a relaxed tick, or brought there by the rows' linearisation error) must
    open."""
    return dt * (approach - gain * (d - aim) / (influence - aim))


def damper_firm(d: np.ndarray, approach: np.ndarray, dt: float, gain: float, aim: np.ndarray,
                safety: float, influence: float) -> np.ndarray:
    """The rows' firm lower bounds, held when the rows as stated cannot all hold (the push
    back out to the aim dropped first): damper_lower's above the aim; between it and d_s a
    pair may not close; inside d_s it must open (the damper toward d_s, at the same slope)."""
    gap = np.where(d >= aim, d - aim, np.minimum(d - safety, 0.0))
    return dt * (approach - gain * gap / (influence - aim))


class CollisionAvoidance:
    """Inequality rows that keep every watched pair of ``scene`` at least d_s apart.

    ``defer_rows`` (default True): on the kernel path, a tick that finds its pairs itself
    leaves out the rows that cannot bind its step (proven after the solve; see
    docs/kernel.md): the same step, the same reports. False: every row, always (to compare).
    """

    kind = "inequality"
    relaxable = True

    def __init__(self, scene: CollisionScene, gain: float = DEFAULT_GAIN,
                 name: str = "collisions"):
        self.scene, self.gain, self.name = scene, gain, name
        self._pairs = np.zeros(0, dtype=int)  # the last tick's rows' pairs
        self._checked_dt = None
        self._rows = np.zeros((0, scene.model.nv))
        self._lower = self._d = self._approach = np.zeros(0)
        self._dt = 0.0
        self._aims = self._aims_key = None
        self._trial = None  # a scratch Configuration for limit_step
        self._damper = kernel.compiled.damper_lower if scene.compiled else damper_lower
        self._compiled = self._compiled_key = None  # compiled_rows' CollisionDamper, its key
        self._upper = np.zeros(0)  # +inf, as many as the rows (a view of it)
        self._stale = None  # the CollisionDamper whose rows were the last tick's, unread
        self.defer_rows = True

    @property
    def gain(self) -> float:
        """The closing speed (m/s) allowed at the influence distance."""
        return self._gain

    @gain.setter
    def gain(self, gain: float) -> None:
        if not (np.isfinite(gain) and gain > 0):
            raise WbikError(f"collision gain must be > 0 m/s, got {gain}")
        self._gain = float(gain)
        self._checked_dt = None

    @property
    def aim(self) -> float:
        """The distance the rows aim at: ROW_MARGIN outside d_s (less if d_i is that near)."""
        ds, di = self.scene.safety_distance, self.scene.influence_distance
        return ds + min(ROW_MARGIN, 0.25 * (di - ds))

    @property
    def aims(self) -> np.ndarray:
        """Each pair's aim (m, by index into ``scene.pairs``): the rows' aim, or the pair's
        distance at the default posture if nearer (but not inside d_s): a pair that starts
        that near (TALOS's thighs, 11.85 mm apart at half sitting) is held there rather than
        pushed out to the aim at the expense of the tasks."""
        scene = self.scene
        key = (scene.safety_distance, self.aim)
        if key != self._aims_key:  # (a distance Coal could not give: the rows' aim)
            at_default = np.nan_to_num(scene.default_distances, nan=np.inf)
            self._aims = np.clip(at_default, *key)
            self._aims_key = key
        return self._aims

    def check_dt(self, dt: float) -> None:
        """A clear error if gain * dt would let a pair close past the rows' span in a tick."""
        span = self.scene.influence_distance - self.aim
        if self.gain * dt > span:
            raise WbikError(
                f"collision gain {self.gain} m/s x dt {dt} s = {self.gain * dt:.4g} m exceeds "
                f"the {span:.4g} m between the influence distance and the rows' aim (the safety "
                "distance + 2 mm): a pair could cross the safety distance within one tick; "
                "lower the gain or widen the distances")
        self._checked_dt = dt

    def rows(self, conf: Configuration, dt: float):
        """(C, l, u) for this tick: one row per pair within the influence distance."""
        if dt != self._checked_dt:
            self.check_dt(dt)
        scene = self.scene
        D = scene.distances(conf)
        self._rows, self._pairs, self._d, self._approach, self._dt = (
            D.rows, D.pair, D.d, D.approach, dt)
        self._lower = self._damper(D.d, D.approach, dt, self.gain, self.aims[D.pair],
                                   scene.influence_distance)
        self._stale = None
        if len(self._upper) < len(D):
            self._upper = np.full(2 * len(D), INF)
        return self._rows, self._lower, self._upper[:len(D)]

    def compiled_rows(self, conf: Configuration, dt: float, slot: int):
        """Before a tick whose rows the kernel writes itself (``StackKernel.step_collisions``,
        at the stack's slot): (the kernel's writer of these rows, a CollisionDamper; whether
        the scene's pairs within range must be found anew), or None when the kernel cannot
        write them this tick (an obstacle moves by itself: its approach rates are found
        here)."""
        if dt != self._checked_dt:
            self.check_dt(dt)
        scene = self.scene
        fresh = scene.fresh(conf)
        if fresh is None:
            return None
        self._dt = dt
        ds, di = scene.safety_distance, scene.influence_distance
        # (the damper holds them: made anew when one changes)
        key = (slot, self.gain, ds, di, self.defer_rows)
        if key != self._compiled_key:
            self._compiled = kernel.compiled.CollisionDamper(
                scene._compiled, slot, self.gain, self.aim, self.aims.tolist(), di,
                ds, ds - STEP_TOLERANCE)
            self._compiled.defer = bool(self.defer_rows)
            self._compiled_key = key
        return self._compiled, fresh

    def kernel_ticked(self, stamp) -> None:
        """After the kernel's tick at conf's stamp: this tick's rows and the scene's
        distances are the kernel's, read when asked for."""
        self._stale = damper = self._compiled
        self.scene.found_by(damper, None if damper.checked else stamp)

    def _settle(self) -> None:
        if self._stale is not None:  # (the kernel's tick: its rows, read once asked for)
            self._pairs, self._d, *_, self._rows = self._stale.found()
            self._approach = 0.0  # (the kernel's obstacles stand still)
            self._lower = self._stale.lower()
            self._stale = None

    def firm_lower(self) -> np.ndarray:
        """The last tick's rows' firm lower bounds (``damper_firm``)."""
        self._settle()
        scene = self.scene
        return damper_firm(self._d, self._approach, self._dt, self.gain,
                           self.aims[self._pairs], scene.safety_distance,
                           scene.influence_distance)

    @property
    def row_ids(self) -> np.ndarray:
        """The last tick's rows by pair (indices into ``scene.pairs``): a row's identity
        across ticks (ConstraintRows.keys)."""
        self._settle()
        return self._pairs

    @property
    def labels(self) -> list[str]:
        """The last tick's rows by pair name (``geometry_a/geometry_b``), for reports."""
        self._settle()
        names = self.scene.pair_names
        return [names[k] for k in self._pairs]

    def _at_end(self, conf, dq, fraction, D, pairs, start, at_q):
        """The checked pairs (with their distances at q, start) and their distances at
        q (+) fraction dq, the pairs that step may bring below the floor added to them
        (``CollisionScene.at_risk``; at_q: the geometry placements at q)."""
        if self._trial is None:
            self._trial = Configuration(self.scene.robot, frames=[])  # joints suffice
        self._trial.update(pin.integrate(self.scene.model, conf.q, fraction * dq))
        hold = self.scene.safety_distance - STEP_TOLERANCE
        risk, lower = self.scene.at_risk(at_q, self._trial.data, D, pairs, hold)
        pairs, start = np.concatenate([pairs, risk]), np.concatenate([start, lower])
        return pairs, start, self.scene.pair_distances(self._trial, pairs)

    def limit_step(self, conf: Configuration, dq: np.ndarray) -> float:
        """The fraction f of the step dq such that q (+) f dq keeps every checked pair above
        its floor (d_s less STEP_TOLERANCE, or where it is if already deeper): 1 when the
        full step does (or no pair is checked); else the fraction at which the worst pair's
        distance, interpolated between the start and the full step, meets its floor, less a
        tenth, if that holds; else the first of its halves that does (up to SHORTER_STEPS of
        them); else 0. Checked: the pairs inside d_s, and any pair the step may carry below
        the floor (``CollisionScene.at_risk``: its distance less how far its geometries'
        points move), however far it starts (a long step can cross the influence distance
        and d_s within one tick: the rows bound only the pairs within range, and only to
        first order)."""
        D, ds = self.scene.distances(conf), self.scene.safety_distance
        hold = ds - STEP_TOLERANCE
        fraction = self.scene.compiled_limit_step(conf, dq, D, ds, hold)
        if fraction is not None:  # (the same rule, in the kernel)
            return fraction
        near = np.flatnonzero(D.d < ds)
        at_q = self.scene.placements(conf.data)
        pairs, start, end = self._at_end(conf, dq, 1.0, D, D.pair[near], D.d[near], at_q)
        floor = np.minimum(start, hold)
        if np.all(end >= floor):
            return 1.0
        falling = end < floor
        if not np.any(falling):  # (only NaN distances)
            return 0.0
        fraction = 0.9 * float(np.min((start[falling] - floor[falling]) /
                                      (start[falling] - end[falling])))
        # Along a long step the distance can be far from linear (a leg swung through the base
        # early in it): then halves of that fraction, a few (else the same step, refused at
        # every tick, would hold the robot still out of the rows' range)
        for _ in range(SHORTER_STEPS + 1):
            if not fraction > 0:
                break
            pairs, start, end = self._at_end(conf, dq, fraction, D, pairs, start, at_q)
            if np.all(end >= np.minimum(start, hold)):
                return fraction
            fraction *= 0.5
        return 0.0

    def active_rows(self, dq: np.ndarray, tolerance: float = 1e-9) -> int:
        """How many of the last tick's rows the step dq holds at their bound."""
        self._settle()
        if not len(self._lower):
            return 0
        return int(np.sum(self._rows @ dq <= self._lower + tolerance))
