"""CollisionScene: the robot's collision geometry, the obstacles, the pairs to watch, and per
configuration the signed distance, witness points and normal of every pair within the
influence distance.

Geometry: Coal shapes in a Pinocchio GeometryModel of our own; the robot's meshes as their
convex hulls by default (Coal builds them: distances several hundred times cheaper than on
the meshes, and conservative, since a hull contains its mesh), exact meshes on request.
Per configuration: the geometry placements (one C++ call), a broad phase (Pinocchio's
dynamic AABB tree with every pair's security margin set to the influence distance), Coal's
collision test with that margin on the candidates it returns, and Coal's distance only for
the pairs within the influence distance: far-apart pairs cost nearly nothing.

Signs: for a pair (a, b), ``d`` is the signed distance (negative when they overlap), ``n``
the unit normal from a to b (world axes) for both separated and overlapping shapes, so
``d_dot = n . (v_b(p_b) - v_a(p_a))`` with the witness points p_a on a and p_b on b.
The robot geometry is always a; an obstacle is always b.
"""

from __future__ import annotations

import numbers
import os
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from .. import kernel
from ..configuration import Configuration
from ..errors import UnknownNameError, WbikError
from ..robot import Robot
from .obstacles import Obstacle
from .pairs import collision_geometry, select_pairs

DEFAULT_SAFETY_DISTANCE = 0.01  # m
DEFAULT_INFLUENCE_DISTANCE = 0.05  # m
# Up to this many pairs the kernel takes every pair as a candidate, its temporal coherence
# as the broad phase (cheaper than the AABB tree's update and traversal), unless the
# geometry jumped further than the influence distance since its last pass (docs/kernel.md)
EVERY_PAIR_LIMIT = 2000
# The kernel runs a pass's Coal queries on this many threads where the process may run on as
# many cores (the caller and one worker: docs/kernel.md)
DEFAULT_THREADS = 2


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a x b of two K x 3 arrays (np.cross costs twice as much on small arrays)."""
    return np.column_stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
                            a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]])


def _extent(shape) -> tuple[np.ndarray, float]:
    """A ball (centre in the shape's frame, radius) holding the shape: around its local box's
    centre through its farthest vertex (a convex or a mesh), a sphere itself, else through the
    box's corners; a half-space's radius is infinite."""
    if isinstance(shape, (coal.Halfspace, coal.Plane)):
        return np.zeros(3), np.inf
    if isinstance(shape, coal.Sphere):
        return np.zeros(3), shape.radius
    shape.computeLocalAABB()
    box = shape.aabb_local
    centre = 0.5 * (np.asarray(box.min_) + np.asarray(box.max_))
    points = np.asarray(box.max_)[None]
    if isinstance(shape, coal.ConvexBase) and shape.num_points:
        points = np.asarray(shape.points())
    elif isinstance(shape, coal.BVHModelBase) and shape.num_vertices:
        points = np.asarray(shape.vertices())
    return centre, float(np.max(np.linalg.norm(points - centre, axis=1)))


@dataclass
class Distances:
    """The pairs within the influence distance at one configuration (K of them).

    pair: index into ``CollisionScene.pairs``; d: signed distance (m); p_a, p_b: witness
    points (K x 3, world); n: unit normal from a to b (K x 3, world); rows: the distance's
    Jacobian dd/dq (K x nv), so that d_dot = rows @ v (+ an obstacle's own motion).
    approach: the rate (m/s) at which a moving obstacle closes each pair by itself.
    """

    pair: np.ndarray
    d: np.ndarray
    p_a: np.ndarray
    p_b: np.ndarray
    n: np.ndarray
    rows: np.ndarray
    approach: np.ndarray

    def __len__(self) -> int:
        return len(self.pair)


class CollisionScene:
    """Self-collision pairs of a robot and pairs of robot geometry against obstacles.

    self_collision: watch the robot's own pairs (all pairs minus adjacent links, minus the
        SRDF's disabled pairs, minus pairs within the safety distance at the default posture,
        with ``include``/``exclude`` link-name patterns; see ``collision.pairs``).
    obstacles: Obstacle objects; each is paired with every robot geometry that is not on the
        link carrying it (for a world obstacle: not on a link fixed to the world, which
        could not move away).
    threads: how many threads the compiled kernel runs Coal's queries on (default
        ``DEFAULT_THREADS``, at most the cores this process may run on; 1: the calling
        thread alone). The results do not depend on it; the Python path runs on the calling
        thread.
    """

    def __init__(self, robot: Robot, obstacles: list[Obstacle] = (), *,
                 self_collision: bool = True,
                 safety_distance: float = DEFAULT_SAFETY_DISTANCE,
                 influence_distance: float = DEFAULT_INFLUENCE_DISTANCE,
                 include=(), exclude=(), exact_meshes: bool = False,
                 threads: int | None = None):
        if not (np.isfinite(safety_distance) and safety_distance >= 0):
            raise WbikError(f"safety_distance must be >= 0 m, got {safety_distance}")
        if not (np.isfinite(influence_distance) and influence_distance > safety_distance):
            raise WbikError(f"influence_distance ({influence_distance} m) must be greater than "
                            f"safety_distance ({safety_distance} m)")
        if threads is None:  # (the cores this process may run on)
            cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") \
                else os.cpu_count() or 1
            threads = min(DEFAULT_THREADS, cores)
        elif isinstance(threads, bool) or not isinstance(threads, numbers.Integral) \
                or threads < 1:
            raise WbikError(f"threads must be an integer >= 1, got {threads!r}")
        self.threads = int(threads)
        self.robot, self.model = robot, robot.model
        self.safety_distance, self.influence_distance = safety_distance, influence_distance
        self.exact_meshes = exact_meshes
        geometry = collision_geometry(robot, exact_meshes)
        self.robot_geometries = len(geometry.geometryObjects)
        pairs: list[tuple[int, int]] = []
        self.disabled: dict[tuple[int, int], str] = {}
        at_default: list[float] = []
        if self_collision:
            selection = select_pairs(robot, geometry, safety_distance=safety_distance,
                                     include=include, exclude=exclude)
            pairs += list(selection.enabled)
            at_default = [selection.distances[p] for p in pairs]
            self.disabled = dict(selection.disabled)
        elif include or exclude:
            raise WbikError("include/exclude filter self-collision pairs: set self: true")
        self.obstacles = list(obstacles)
        names = [o.name for o in self.obstacles]
        if len(set(names)) != len(names):
            raise WbikError(f"obstacle names must be unique, got {names}")
        self._slots = []  # per obstacle: (obstacle, geometry index, parent, version placed)
        for obstacle in self.obstacles:
            if obstacle.frame is None:
                joint, frame = 0, 0
            else:
                frame = robot.frame_id(obstacle.frame)
                joint = self.model.frames[frame].parentJoint
            # the geometry placement is relative to the carrying joint
            parent = self.model.frames[frame].placement if obstacle.frame else pin.SE3.Identity()
            index = geometry.addGeometryObject(pin.GeometryObject(
                f"obstacle:{obstacle.name}", joint, frame, parent * obstacle.target,
                obstacle.geometry(exact_meshes)))
            for i in range(self.robot_geometries):
                if geometry.geometryObjects[i].parentJoint != joint:
                    pairs.append((i, index))
            self._slots.append((obstacle, index, parent, obstacle.version))
        if not pairs:
            raise WbikError("no collision pair to watch: the robot has no enabled "
                            "self-collision pair and there is no obstacle")
        for a, b in pairs:
            geometry.addCollisionPair(pin.CollisionPair(a, b))
        self.geometry, self.pairs = geometry, pairs
        # each pair's distance (m) at the robot's default posture (inf for an obstacle's)
        self.default_distances = np.array(at_default + [np.inf] * (len(pairs) - len(at_default)))
        self.names = [g.name for g in geometry.geometryObjects]
        self.pair_names = [f"{self.names[a]}/{self.names[b]}" for a, b in pairs]
        self.geometry_data = pin.GeometryData(geometry)
        for request in self.geometry_data.collisionRequests:
            request.security_margin = influence_distance
        self._broad = pin.BroadPhaseManager_DynamicAABBTreeCollisionManager(
            self.model, geometry, self.geometry_data)
        self._geometry_a, self._geometry_b = np.array(pairs).T
        self._joint_a = np.array([geometry.geometryObjects[a].parentJoint for a, _ in pairs])
        self._joint_b = np.array([geometry.geometryObjects[b].parentJoint for _, b in pairs])
        self._obstacle_of = {index: obstacle for obstacle, index, _, _ in self._slots}
        # The AABB tree misses pairs with a half-space (its box is unbounded; seen: links
        # 3-5 cm above a floor left out): those pairs skip the broad phase.
        planes = {index for obstacle, index, _, _ in self._slots if obstacle.shape == "plane"}
        self._unbounded = [k for k, (_, b) in enumerate(pairs) if b in planes]
        # support[j, k] = 1 when velocity k moves joint j (k on the path from the root to j)
        support = np.zeros((self.model.njoints, self.model.nv))
        for j in range(1, self.model.njoints):
            k = j
            while k > 0:
                i, n = self.model.idx_vs[k], self.model.nvs[k]
                support[j, i:i + n] = 1.0
                k = self.model.parents[k]
        self._support = support
        # the placements, broad and narrow phase and the rows in the kernel (None on the
        # Python path)
        self._compiled = None if not kernel.active() else kernel.compiled.CollisionNarrow(
            self.model, geometry, self.geometry_data, self._joint_a.tolist(),
            self._joint_b.tolist(), broad=self._broad, unbounded=self._unbounded,
            every_pair=len(pairs) <= EVERY_PAIR_LIMIT, threads=self.threads)
        self._cache_key = None
        self._extent = None  # (centres, radii) of the geometries, made on first use
        self._last: Distances | None = None
        self._pending = None  # the kernel object holding the last distances, read on demand
        self._kept_guess: dict[int, tuple] = {}  # per pair: its kept GJK warm start (_narrow)

    @property
    def compiled(self) -> bool:
        """Whether the kernel computes this scene's distances (else the Python path)."""
        return self._compiled is not None

    @property
    def last(self) -> Distances | None:
        """The pairs within range at the last configuration computed (None before one)."""
        if self._pending is not None:  # found by a kernel tick: its arrays, made on demand
            self._last = self._with_approach(*self._pending.found())
            self._pending = None
        return self._last

    @property
    def moving(self) -> bool:
        """Whether an obstacle moves by itself (a motion gives it a velocity)."""
        return any(o.feedforward is not None for o in self.obstacles)

    # ---- names ---------------------------------------------------------------------------
    def pair_index(self, name: str) -> int:
        """The index of a pair named ``geometry_a/geometry_b``."""
        if name in self.pair_names:
            return self.pair_names.index(name)
        raise UnknownNameError("collision pair", name, self.pair_names)

    def obstacle(self, name: str) -> Obstacle:
        for o in self.obstacles:
            if o.name == name:
                return o
        raise UnknownNameError("obstacle", name, [o.name for o in self.obstacles])

    def obstacle_geometries(self) -> list[tuple[Obstacle, int]]:
        """(obstacle, its geometry index) for every obstacle; after ``distances(conf)``,
        ``geometry_data.oMg[index]`` is its world placement."""
        return [(obstacle, index) for obstacle, index, _, _ in self._slots]

    # ---- per configuration ---------------------------------------------------------------
    def _place_obstacles(self) -> bool:
        """Each obstacle whose pose was set since at its new pose; the cached distances
        dropped if one moved. Returns whether one moves by itself (``moving``)."""
        moving = False
        for k, (obstacle, index, parent, version) in enumerate(self._slots):
            if obstacle.version != version:
                self.geometry.geometryObjects[index].placement = parent * obstacle.target
                self._slots[k] = (obstacle, index, parent, obstacle.version)
                self._cache_key = None
            moving = moving or obstacle.feedforward is not None
        return moving

    def distances(self, conf: Configuration) -> Distances:
        """The pairs within the influence distance at conf (updated), computed once per
        configuration and obstacle placement (cached)."""
        self._place_obstacles()
        key = conf.stamp
        if key == self._cache_key and self.last is not None:
            return self.last
        if self._compiled is not None:  # the same passes in one call, with temporal
            # coherence (docs/kernel.md)
            self._last = self._with_approach(*self._compiled.near(conf.data,
                                                                  self.influence_distance))
        else:
            model, data, geometry, gdata = (self.model, conf.data, self.geometry,
                                            self.geometry_data)
            pin.updateGeometryPlacements(model, data, geometry, gdata)
            self._broad.update(False)
            callback = pin.CollisionCallBackCollect(geometry, gdata, False)
            self._broad.collide(callback)
            candidates = sorted({*callback.pair_indexes, *self._unbounded})
            # Coal's collision test with the security margin d_i says exactly which
            # candidates are within d_i (tested), at about a third of a distance's cost
            collide = pin.computeCollision
            near = [k for k in candidates if collide(geometry, gdata, k)]
            self._last = self._narrow(conf, near, self.influence_distance)
        self._pending = None
        self._cache_key = key
        return self._last

    def fresh(self, conf: Configuration) -> bool | None:
        """Before the kernel finds the pairs within range at conf itself: the obstacles
        placed, and whether it must (False: ``distances(conf)`` found them, the narrow
        phase holds them); None when an obstacle moves by itself (``moving``: the kernel
        cannot write the rows)."""
        if self._place_obstacles():
            return None
        return conf.stamp != self._cache_key or self._pending is not None or self._last is None

    def found_by(self, source, key) -> None:
        """The kernel found this tick's pairs within range: ``source.found()`` gives them
        (read on demand); key: conf's stamp they hold at, None when the geometry
        placements no longer match it."""
        self._pending, self._last, self._cache_key = source, None, key

    def pair_distances(self, conf: Configuration, pairs) -> np.ndarray:
        """The signed distances of the given pairs (indices into ``pairs``) at conf
        (updated), whatever they are; no broad phase, no rows, no cache, and Coal's warm
        starts left as they were (a trial step's placements must not start the next
        tick's distances)."""
        self._cache_key = None  # the placements no longer match the cached configuration
        if self._compiled is not None:
            return self._compiled.pair_distances(conf.data, list(pairs))
        geometry, gdata = self.geometry, self.geometry_data
        pin.updateGeometryPlacements(self.model, conf.data, geometry, gdata)
        out = np.empty(len(pairs))
        for i, k in enumerate(pairs):  # (each GJK warm start left as it was: see _narrow)
            request = gdata.distanceRequests[int(k)]
            guess = request.cached_gjk_guess.copy(), request.cached_support_func_guess.copy()
            out[i] = pin.computeDistance(geometry, gdata, int(k)).min_distance
            request.cached_gjk_guess, request.cached_support_func_guess = guess
        return out

    def compiled_limit_step(self, conf: Configuration, dq: np.ndarray, D: Distances,
                            near: float, floor: float) -> float | None:
        """``CollisionAvoidance.limit_step``'s fraction of dq for the pairs of D (at conf)
        nearer than ``near``, each with the floor min(d, floor), and the pairs the step may
        bring below ``floor`` (``at_risk``): their selection, trial kinematics and distances
        in one kernel call; None on the Python path."""
        if self._compiled is None:
            return None
        fraction = self._compiled.limit_step(conf.q, dq, D.pair, D.d, near, floor,
                                             self.influence_distance)
        if self._compiled.checked:  # the placements end at a trial configuration
            self._cache_key = None
        return fraction

    def placements(self, data) -> tuple[np.ndarray, np.ndarray]:
        """Every geometry's world placement at ``data``'s kinematics (updated): rotations
        (G x 3 x 3) and translations (G x 3), copies."""
        pin.updateGeometryPlacements(self.model, data, self.geometry, self.geometry_data)
        self._cache_key = None  # (data may hold another configuration than the cached one)
        oMg = self.geometry_data.oMg
        return np.array([M.rotation for M in oMg]), np.array([M.translation for M in oMg])

    def at_risk(self, at_q, data, D: Distances, checked, floor: float):
        """The pairs besides ``checked`` that a step from the placements ``at_q``
        (``placements``) to ``data``'s kinematics may bring below ``floor``: (their indices,
        their distances at q or a lower bound). A pair's distance falls by no more than its
        two geometries' points move, and a point within r of a centre c by no more than
        |M c - M0 c| + r |R - R0| (spectral norm); D holds the pairs within range at q, the
        others are at least the influence distance apart there."""
        (R0, p0), (R1, p1) = at_q, self.placements(data)
        centre, radius = self._extents()
        moves = np.linalg.norm(np.einsum("gij,gj->gi", R1 - R0, centre) + p1 - p0, axis=1)
        turns = np.linalg.norm(R1 - R0, axis=(1, 2)) / np.sqrt(2.0)  # (Frobenius / sqrt 2)
        bounded = np.isfinite(radius)  # a half-space: 0 if it stayed in place, else infinite
        motion = np.where(bounded, moves + np.where(bounded, radius, 0.0) * turns,
                          np.where((moves == 0) & (turns == 0), 0.0, np.inf))
        lower = np.full(len(self.pairs), self.influence_distance)
        lower[D.pair] = D.d
        a, b = self._geometry_a, self._geometry_b
        risk = ~(motion[a] + motion[b] <= lower - floor)  # (NaN: at risk)
        risk[np.asarray(checked, dtype=int)] = False
        k = np.flatnonzero(risk)
        return k, lower[k]

    def _extents(self) -> tuple[np.ndarray, np.ndarray]:
        """Per geometry, a centre and a radius (its own frame) holding all its points."""
        if self._extent is None:
            centres, radii = zip(*(_extent(g.geometry) for g in self.geometry.geometryObjects))
            self._extent = np.array(centres), np.array(radii)
        return self._extent

    def _narrow(self, conf, candidates, below) -> Distances:
        """Coal's distance for each candidate pair (placements up to date); those below
        ``below`` kept, with their rows."""
        geometry, gdata, distance = self.geometry, self.geometry_data, pin.computeDistance
        found = []
        for k in candidates:
            # A pair's GJK warm start changes once, at its first distance within range (as
            # the kernel's CollisionNarrow.distance): a function of its placements since
            request, kept = gdata.distanceRequests[k], self._kept_guess.get(k)
            if kept is None:
                before = request.cached_gjk_guess.copy(), request.cached_support_func_guess.copy()
            result = distance(geometry, gdata, k)
            if kept is not None:
                request.cached_gjk_guess, request.cached_support_func_guess = kept
            elif result.min_distance < below:
                self._kept_guess[k] = (request.cached_gjk_guess.copy(),
                                       request.cached_support_func_guess.copy())
            else:
                request.cached_gjk_guess, request.cached_support_func_guess = before
            if result.min_distance < below:
                found.append((k, result.min_distance, result.getNearestPoint1(),
                              result.getNearestPoint2(), result.normal))
        return self._assemble(conf.data, found)

    def _assemble(self, data, found) -> Distances:
        K, nv = len(found), self.model.nv
        if not K:
            empty = np.zeros((0, 3))
            return Distances(np.zeros(0, dtype=int), np.zeros(0), empty, empty, empty,
                             np.zeros((0, nv)), np.zeros(0))
        pair = np.fromiter((f[0] for f in found), dtype=int, count=K)
        d = np.fromiter((f[1] for f in found), dtype=float, count=K)
        # p_a, p_b, n as K x 3 arrays, from one concatenation (unpacking costs 5x more)
        pa, pb, n = np.concatenate([f[i] for i in (2, 3, 4) for f in found]).reshape(3, K, 3)
        # n . v(p) = n . v_origin + (p x n) . omega, from the world-frame joint Jacobians:
        # one product for both sides, [n, p_b x n; n, p_a x n] @ J
        both = np.empty((2 * K, 6))
        both[:K, :3] = both[K:, :3] = n
        both[:, 3:] = _cross(np.vstack([pb, pa]), np.vstack([n, n]))
        M = both @ data.J
        rows = M[:K] * self._support[self._joint_b[pair]] \
            - M[K:] * self._support[self._joint_a[pair]]
        return self._with_approach(pair, d, pa, pb, n, rows)

    def _with_approach(self, pair, d, pa, pb, n, rows) -> Distances:
        """The Distances, with the rate at which moving obstacles close their pairs."""
        approach = np.zeros(len(pair))
        moving = any(o.feedforward is not None for o in self.obstacles)
        for i, k in enumerate(pair) if moving else ():
            obstacle = self._obstacle_of.get(self.pairs[k][1])
            if obstacle is not None and obstacle.feedforward is not None:
                # an obstacle's own twist closes (or opens) the pair
                v = obstacle.feedforward[:3]  # a position path gives no angular part
                w = obstacle.feedforward[3:6] if len(obstacle.feedforward) == 6 else v * 0
                centre = self.geometry_data.oMg[self.pairs[k][1]].translation
                approach[i] = -n[i] @ (v + np.cross(w, pb[i] - centre))
        return Distances(pair, d, pa, pb, n, rows, approach)

    def all_distances(self, conf: Configuration) -> np.ndarray:
        """Every watched pair's signed distance at conf (no broad phase; for checks)."""
        self._place_obstacles()
        return self.pair_distances(conf, range(len(self.pairs)))
