"""Self-collision pairs: which pairs of a robot's collision geometries to watch.

Every pair of geometries starts enabled and is disabled, with a reason, when

- ``"adjacent"``: both geometries are on the same joint (links welded by fixed joints, or fused
  by locked joints) or one's joint is the parent of the other's: they touch by construction;
- ``"srdf"``: the robot's SRDF disables it (its ``disable_collisions`` entries);
- ``"excluded"``: it matches an ``exclude`` pattern pair;
- ``"default"``: its distance at the default posture is below the safety distance (what
  MoveIt calls a default collision; shipped SRDFs of humanoids leave a few dozen such pairs).

The first reason that applies is the one recorded, in that order, so ``"default"`` names only
pairs that would otherwise be watched (and only those are evaluated and warned about).
``include`` patterns then re-enable every pair they name, whatever its reason, adjacent and
default pairs included: the user asked for them. Patterns are pairs ``(a, b)`` of link or
geometry names, fnmatch globs allowed (``"arm_left_*"``), matched in either order; the robot's
own ``collision_include`` / ``collision_exclude`` (registry ``collisions:`` block) come first.

A geometry's link is the frame it hangs on (``model.frames[g.parentFrame]``).
"""

from __future__ import annotations

import fnmatch
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

from ..errors import UnknownNameError, WbikError
from ..robot import Robot, collision_patterns

REASONS = ("adjacent", "srdf", "excluded", "default")


class DefaultCollisionWarning(UserWarning):
    """Pairs closer than the safety distance at the default posture were left out."""


@dataclass
class PairSet:
    """The self-collision pairs of one geometry model, by geometry index (i < j).

    enabled: the pairs to watch, sorted. disabled: every other pair with its reason (one of
    ``REASONS``). names, links: each geometry's name and the link it is on. distances: the
    distance (m) at the posture the selection used, for every pair that was evaluated (all
    enabled pairs, all pairs disabled as "default"). safety_distance: the threshold used.
    """

    enabled: list[tuple[int, int]]
    disabled: dict[tuple[int, int], str]
    names: list[str]
    links: list[str] = field(default_factory=list)
    distances: dict[tuple[int, int], float] = field(default_factory=dict)
    safety_distance: float = 0.0

    def pair_name(self, i: int, j: int) -> str:
        """``"geometry_a/geometry_b"``."""
        return f"{self.names[i]}/{self.names[j]}"

    def link_pair(self, i: int, j: int) -> tuple[str, str]:
        """The links the two geometries are on."""
        return self.links[i], self.links[j]

    def counts(self) -> dict[str, int]:
        """How many pairs are disabled for each reason (every reason listed, 0 included)."""
        out = dict.fromkeys(REASONS, 0)
        for reason in self.disabled.values():
            out[reason] = out.get(reason, 0) + 1
        return out

    def __len__(self) -> int:
        return len(self.enabled)


# ---- geometry ---------------------------------------------------------------------------------
def collision_geometry(robot: Robot, exact_meshes: bool = False) -> pin.GeometryModel:
    """A copy of the robot's collision geometry with no collision pair.

    Meshes are replaced by their convex hulls (a hull contains its mesh, so distances are
    conservative, and they cost a fraction of a mesh's) unless ``exact_meshes``; primitives
    (boxes, cylinders, spheres, capsules) stay as they are. The robot's own model is untouched.
    """
    source = robot.collision_model
    if source is None or source.ngeoms == 0:
        raise WbikError(f"robot {robot.name!r} has no collision geometry "
                        "(its URDF has no <collision> elements)")
    geometry = source.clone()  # deep: building hulls must not touch the robot's meshes
    geometry.removeAllCollisionPairs()
    if not exact_meshes:
        for obj in geometry.geometryObjects:
            if isinstance(obj.geometry, coal.BVHModelBase):
                obj.geometry = _convex_hull(obj.geometry, obj.name)
    return geometry


def _convex_hull(mesh: coal.BVHModelBase, name: str):
    try:
        mesh.buildConvexHull(True, "Qt")  # keep the hull's triangles; Qt: triangulated facets
    except (RuntimeError, ValueError) as exc:  # a flat or degenerate mesh: keep the mesh
        warnings.warn(f"collision mesh {name!r}: no convex hull ({exc}); the exact mesh is used",
                      stacklevel=3)
        return mesh
    return mesh.convex


def geometry_links(robot: Robot, geometry: pin.GeometryModel) -> list[str]:
    """The link (frame) name of every geometry."""
    frames = robot.model.frames
    return [frames[g.parentFrame].name for g in geometry.geometryObjects]


def adjacent(model: pin.Model, joint_a: int, joint_b: int) -> bool:
    """Geometries on these joints touch by construction: the same joint, or parent and child."""
    return (joint_a == joint_b or model.parents[joint_a] == joint_b
            or model.parents[joint_b] == joint_a)


def _shared_copy(geometry: pin.GeometryModel) -> pin.GeometryModel:
    """A geometry model with the same objects (shapes shared, not copied) and no pairs."""
    copy = pin.GeometryModel()
    for obj in geometry.geometryObjects:
        copy.addGeometryObject(obj)
    return copy


# ---- name patterns ----------------------------------------------------------------------------
class _Matcher:
    """Geometry indices matched by link-or-geometry name patterns (globs)."""

    def __init__(self, robot: Robot, names: list[str], links: list[str]):
        self.robot, self.names, self.links = robot, names, links
        self._cache: dict[str, frozenset[int]] = {}

    def indices(self, pattern: str, where: str) -> frozenset[int]:
        if pattern not in self._cache:
            named = zip(self.names, self.links, strict=True)
            found = frozenset(i for i, (n, link) in enumerate(named)
                              if fnmatch.fnmatchcase(n, pattern)
                              or fnmatch.fnmatchcase(link, pattern))
            if not found:
                raise UnknownNameError(
                    "collision link or geometry", pattern, [*self.links, *self.names],
                    f" of robot {self.robot.name!r} ({where})")
            self._cache[pattern] = found
        return self._cache[pattern]

    def pairs(self, patterns: Iterable[tuple[str, str]], where: str) -> set[tuple[int, int]]:
        out: set[tuple[int, int]] = set()
        for a, b in patterns:
            ia, ib = self.indices(a, where), self.indices(b, where)
            out.update((min(i, j), max(i, j)) for i in ia for j in ib if i != j)
        return out


def check_patterns(robot: Robot) -> None:
    """Raise UnknownNameError if a pattern of the robot's own include/exclude matches no
    link and no geometry (called by ``load_robot``: a registry typo fails early)."""
    if robot.collision_model is None:
        if robot.collision_include or robot.collision_exclude:
            raise WbikError(f"robot {robot.name!r} has no collision geometry: its collision "
                            "include/exclude patterns cannot apply")
        return
    g = robot.collision_model
    matcher = _Matcher(robot, [o.name for o in g.geometryObjects], geometry_links(robot, g))
    matcher.pairs(robot.collision_include, "collision include")
    matcher.pairs(robot.collision_exclude, "collision exclude")


# ---- selection --------------------------------------------------------------------------------
def srdf_disabled_pairs(robot: Robot, geometry: pin.GeometryModel) -> set[tuple[int, int]]:
    """The pairs (i < j) of ``geometry`` that the robot's SRDF disables (none without one).

    Pairs of geometries on the same joint are left out: Pinocchio never pairs those (they are
    adjacent anyway).
    """
    if robot.srdf is None:
        return set()
    copy = _shared_copy(geometry)
    copy.addAllCollisionPairs()
    every = {(p.first, p.second) for p in copy.collisionPairs}
    try:
        pin.removeCollisionPairs(robot.model, copy, robot.srdf, False)
    except (RuntimeError, ValueError) as exc:
        raise WbikError(f"cannot read the SRDF {robot.srdf}: {exc}") from exc
    kept = {(p.first, p.second) for p in copy.collisionPairs}
    return {(min(a, b), max(a, b)) for a, b in every - kept}


def pair_distances(robot: Robot, geometry: pin.GeometryModel, pairs: list[tuple[int, int]],
                   q: np.ndarray) -> np.ndarray:
    """Each pair's signed distance (m, negative when they overlap) at configuration q."""
    if not pairs:
        return np.zeros(0)
    copy = _shared_copy(geometry)
    for a, b in pairs:
        copy.addCollisionPair(pin.CollisionPair(a, b))
    data, gdata = robot.model.createData(), copy.createData()
    pin.computeDistances(robot.model, data, copy, gdata, np.asarray(q, dtype=float))
    return np.array([r.min_distance for r in gdata.distanceResults])


def select_pairs(robot: Robot, geometry: pin.GeometryModel, *, safety_distance: float = 0.0,
                 include: Iterable = (), exclude: Iterable = (),
                 q: np.ndarray | None = None) -> PairSet:
    """Choose the self-collision pairs of ``geometry`` (the robot's geometry, as made by
    ``collision_geometry``) to watch; see the module's docstring for the rules.

    safety_distance (m): pairs closer than this at the default posture (``robot.q0``, or
    ``q``) are disabled as "default", with one DefaultCollisionWarning naming a few of them.
    include, exclude: pairs of link-or-geometry name patterns, added to the robot's own.
    ``geometry`` itself is not modified (its collision pairs stay as they are).
    """
    if not np.isfinite(safety_distance):
        raise WbikError(f"safety_distance must be finite, got {safety_distance}")
    model = robot.model
    objects = list(geometry.geometryObjects)
    names = [g.name for g in objects]
    links = geometry_links(robot, geometry)
    joints = [g.parentJoint for g in objects]
    include = (*robot.collision_include, *collision_patterns(include, "include"))
    exclude = (*robot.collision_exclude, *collision_patterns(exclude, "exclude"))
    matcher = _Matcher(robot, names, links)
    included = matcher.pairs(include, "collision include")
    excluded = matcher.pairs(exclude, "collision exclude")
    from_srdf = srdf_disabled_pairs(robot, geometry)

    n = len(objects)
    disabled: dict[tuple[int, int], str] = {}
    evaluate: list[tuple[int, int]] = []
    for i in range(n):
        for j in range(i + 1, n):
            p = (i, j)
            if adjacent(model, joints[i], joints[j]):
                disabled[p] = "adjacent"
            elif p in from_srdf:
                disabled[p] = "srdf"
            elif p in excluded:
                disabled[p] = "excluded"
            if p not in disabled or p in included:
                evaluate.append(p)
    posture = robot.q0 if q is None else np.asarray(q, dtype=float)
    if posture.shape != (model.nq,):
        raise WbikError(f"q has shape {posture.shape}; robot {robot.name!r} has nq {model.nq}")
    found = pair_distances(robot, geometry, evaluate, posture).tolist()
    distances = dict(zip(evaluate, found, strict=True))
    for p, d in distances.items():
        if p not in disabled and d < safety_distance:
            disabled[p] = "default"
    for p in included:
        disabled.pop(p, None)
    enabled = sorted(p for p in ((i, j) for i in range(n) for j in range(i + 1, n))
                     if p not in disabled)
    selection = PairSet(enabled, disabled, names, links, distances, safety_distance)
    default = sorted((p for p, r in disabled.items() if r == "default"), key=distances.get)
    if default:
        where = "the given posture" if q is not None else \
            f"the default posture ({robot.default_posture})"
        shown = ", ".join(f"{selection.pair_name(*p)} ({distances[p]:+.3f} m)"
                          for p in default[:4])
        more = f" and {len(default) - 4} more" if len(default) > 4 else ""
        warnings.warn(DefaultCollisionWarning(
            f"robot {robot.name!r}: {len(default)} self-collision pair"
            f"{'s are' if len(default) > 1 else ' is'} closer than the safety distance "
            f"({safety_distance:g} m) at {where} and left out: {shown}{more}. "
            "Name them in `include` to watch them anyway."), stacklevel=2)
    return selection
