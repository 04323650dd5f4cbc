"""A run's balance as the viewer draws it: the support polygon, the CoM and its projection,
and the contacts that hold, per recorded configuration (from the run's ``BalanceLog``).

Drawn under ``/meshcat/balance`` (see ``draw_balance``):

- ``polygon/<k>``: the k-th support polygon of the run (a new one each time its vertices
  change, i.e. when a contact starts or stops holding), lying at the height of the lowest
  support point, lifted ``LIFT``: ``edge`` (a closed line, green), ``fill`` (translucent
  green), ``margin`` (the polygon shrunk by the margin, a closed line, blue; only with a
  margin > 0 that leaves an area). Each is built once; the one of the current configuration
  has scale 1, the others scale 0.
- ``com``: the CoM (a purple sphere) and ``com_projection``: its vertical projection on the
  polygon's plane (a purple disc, ``normal``; red, ``warning``, within ``NEAR_EDGE`` of the
  shrunk polygon's edge or outside it).
- ``contacts/<name>``: at the pose a contact holds, ``marker``: a triad and its footprint
  (surface contact) or a flat disc (point contact); scale 0 while it does not hold.

The balance markers are drawn over the robot (no depth test), except the polygon's fill.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import meshcat.geometry as mg
import numpy as np

from . import scene

NEAR_EDGE = 0.005  # m: the CoM's projection this close to the shrunk polygon's edge: warning
LIFT = 0.002  # m: the polygon and the projection are drawn this far above the support points

POLYGON_COLOR = 0x1E9E4A  # green: the support polygon's edge and fill
POLYGON_FILL_OPACITY = 0.2
MARGIN_COLOR = 0x1E64E5  # blue: the polygon shrunk by its margin
COM_COLOR = 0x8E24AA  # purple: the CoM and its projection
CONTACT_COLOR = 0x00897B  # teal: a point contact's disc, a surface contact's footprint
WARNING_COLOR = scene.WARNING_COLOR  # the projection near (or past) the shrunk edge

COM_RADIUS = 0.02
PROJECTION_RADIUS = 0.015
DISC_THICKNESS = 0.002
POINT_RADIUS = 0.012
TRIAD_SIZE = 0.06


@dataclass
class PolygonSegment:
    """One support polygon, held by the configurations ``first`` to ``last`` (indices,
    inclusive): ``vertices`` (k x 2, world x-y, in hull order), ``shrunk`` (by the margin;
    None when there is no margin or nothing is left), ``z`` the height it is drawn at."""

    first: int
    last: int
    vertices: np.ndarray
    shrunk: np.ndarray | None
    z: float


@dataclass
class ContactTrack:
    """A contact over a run: its ``type``, the distinct poses it held (4x4, world), per
    configuration the index of the pose it is drawn at (held, or the last one held while
    off), and whether it holds; ``points`` its support points in its frame's axes."""

    type: str
    poses: list[np.ndarray]
    pose_at: list[int]
    holding: list[bool]
    points: np.ndarray | None = None

    def series(self) -> list[np.ndarray]:
        return [self.poses[k] for k in self.pose_at]

    @property
    def moving(self) -> bool:
        return len(self.poses) > 1


@dataclass
class BalanceView:
    """What the viewer draws of a run's balance, per recorded configuration (n of them).

    ``com`` (n x 3), ``plane`` (n heights of the support polygon's plane: the lowest support
    point of the contacts holding, the last known while none holds; None when no contact
    ever holds), ``segments`` and ``segment_at`` (per configuration: the index of its
    polygon, None when there is none), ``near`` (per configuration: the CoM's projection is
    within ``NEAR_EDGE`` of the shrunk polygon's edge, or outside it), ``contacts``."""

    n: int
    margin: float | None
    com: np.ndarray
    plane: np.ndarray | None
    segments: list[PolygonSegment] = field(default_factory=list)
    segment_at: list[int | None] = field(default_factory=list)
    near: list[bool] = field(default_factory=list)
    contacts: dict[str, ContactTrack] = field(default_factory=dict)

    def projection(self, i: int) -> np.ndarray:
        """The CoM's projection at configuration i (a 3-vector on the plane, lifted)."""
        return np.array([self.com[i][0], self.com[i][1], self.plane[i] + LIFT])

    def segment_flags(self, k: int) -> list[bool]:
        """Per configuration: whether polygon k is the one shown."""
        return [s == k for s in self.segment_at]


# ---- from a BalanceLog ------------------------------------------------------------------------
def balance_view(log, contacts=None) -> BalanceView | None:
    """What ``record_html``, ``live`` and ``Viewer.animate`` take (``balance=``) to draw a
    run's support polygon, CoM and contacts; None when ``log`` is None (a run without
    contacts: nothing is drawn).

    ``log`` is the run's BalanceLog (``RunRecord.balance``), or anything with its fields
    (``contacts``, ``margin``, ``com``, ``poses``, ``polygon``, ``distance_inside``);
    ``contacts`` the run's Contact objects (``Setup.contacts``), whose support points put
    the polygon at their height (without them: at the contact frames' height)."""
    if log is None:
        return None
    com = np.array([np.asarray(c, dtype=float).reshape(3) for c in log.com])
    n = len(com)
    points = {c.name: np.asarray(c.points, dtype=float) for c in (contacts or [])
              if getattr(c, "points", None) is not None}
    margin = None if log.margin is None else float(log.margin)
    view = BalanceView(n, margin, com, None)

    lowest = np.full(n, np.nan)  # per q: the lowest support point of the contacts holding
    for name, kind in log.contacts.items():
        held = list(log.poses.get(name, []))[:n]
        held += [None] * (n - len(held))
        P = points.get(name, np.zeros((1, 3)))
        for i, T in enumerate(held):
            if T is not None:
                T = np.asarray(T, dtype=float)
                z = float(np.min(P @ T[:3, :3].T[:, 2] + T[2, 3]))
                lowest[i] = z if np.isnan(lowest[i]) else min(lowest[i], z)
        track = _contact_track(kind, held, P if name in points else None)
        if track is not None:
            view.contacts[name] = track
    known = np.flatnonzero(~np.isnan(lowest))
    if len(known):
        plane = lowest.copy()
        plane[: known[0]] = lowest[known[0]]
        for i in range(known[0] + 1, n):  # carry the last known height while none holds
            if np.isnan(plane[i]):
                plane[i] = plane[i - 1]
        view.plane = plane

    polygons = list(log.polygon)[:n]
    polygons += [np.zeros((0, 2))] * (n - len(polygons))
    inside = list(getattr(log, "distance_inside", []) or [])
    view.segment_at = [None] * n
    view.near = [False] * n
    for i, P in enumerate(polygons):
        P = np.asarray(P, dtype=float).reshape(-1, 2)
        if len(P) == 0 or view.plane is None:
            continue
        last = view.segments[-1] if view.segments else None
        if last is not None and last.last == i - 1 and np.array_equal(last.vertices, P):
            last.last = i
        else:
            view.segments.append(PolygonSegment(i, i, P.copy(), shrink(P, margin or 0.0)
                                                 if margin else None,
                                                 float(view.plane[i]) + LIFT))
        view.segment_at[i] = len(view.segments) - 1
        d = float(inside[i]) if len(inside) == n else distance_inside(P, com[i][:2])
        view.near[i] = bool(d - (margin or 0.0) < NEAR_EDGE)  # NaN: not near
    return view


def _contact_track(kind: str, held: list, points) -> ContactTrack | None:
    """A contact's drawn poses and flags, from its held pose per q (None while off); None
    when it never holds (it is never drawn)."""
    first = next((T for T in held if T is not None), None)
    if first is None:
        return None
    poses: list[np.ndarray] = []
    pose_at, holding = [], []
    current = np.asarray(first, dtype=float)
    for T in held:
        if T is not None:
            current = np.asarray(T, dtype=float)
        if kind == "point":  # a flat disc at the held point, world-aligned
            M = np.eye(4)
            M[:3, 3] = current[:3, 3]
        else:
            M = current
        if not poses or not np.array_equal(poses[-1], M):
            poses.append(M.copy())
        pose_at.append(len(poses) - 1)
        holding.append(T is not None)
    return ContactTrack(kind, poses, pose_at, holding, points)


# ---- polygons ---------------------------------------------------------------------------------
def edges(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(outward unit normals k x 2, offsets k) of a convex polygon's edges (vertices in
    order, either way round): n . x <= b inside."""
    V = np.asarray(vertices, dtype=float).reshape(-1, 2)
    d = np.roll(V, -1, axis=0) - V
    area = float(np.sum(V[:, 0] * np.roll(V[:, 1], -1) - np.roll(V[:, 0], -1) * V[:, 1]))
    normals = np.column_stack([d[:, 1], -d[:, 0]]) * (1.0 if area >= 0 else -1.0)
    length = np.linalg.norm(normals, axis=1)
    keep = length > 1e-12
    normals = normals[keep] / length[keep, None]
    return normals, np.sum(normals * V[keep], axis=1)


def distance_inside(vertices: np.ndarray, point) -> float:
    """How far a point is inside a convex polygon (m; negative outside): the smallest
    distance to the lines of its edges; NaN for fewer than 3 vertices."""
    if len(vertices) < 3:
        return float("nan")
    normals, offsets = edges(vertices)
    return float(np.min(offsets - normals @ np.asarray(point, dtype=float)))


def shrink(vertices: np.ndarray, margin: float) -> np.ndarray | None:
    """The convex polygon with every edge moved ``margin`` inwards (vertices in the same
    turning sense); None when nothing with an area is left."""
    V = np.asarray(vertices, dtype=float).reshape(-1, 2)
    if len(V) < 3:
        return None
    normals, offsets = edges(V)
    P = [v for v in V]
    for n, b in zip(normals, offsets - margin):  # clip by each half-plane n . x <= b
        out = []
        for k, a in enumerate(P):
            c = P[(k + 1) % len(P)]
            da, dc = float(n @ a - b), float(n @ c - b)
            if da <= 0:
                out.append(a)
            if (da <= 0) != (dc <= 0):
                out.append(a + (c - a) * (da / (da - dc)))
        P = [p for k, p in enumerate(out) if k == 0 or np.linalg.norm(p - out[k - 1]) > 1e-9]
        if len(P) > 1 and np.linalg.norm(P[0] - P[-1]) <= 1e-9:
            P.pop()
        if len(P) < 3:
            return None
    P = np.array(P)
    area = 0.5 * abs(float(np.sum(P[:, 0] * np.roll(P[:, 1], -1)
                                  - np.roll(P[:, 0], -1) * P[:, 1])))
    return P if area > 1e-10 else None


# ---- drawing ----------------------------------------------------------------------------------
def _overlay(color, opacity: float = 1.0) -> mg.MeshBasicMaterial:
    """A flat material drawn over the robot (no depth test)."""
    return mg.MeshBasicMaterial(color=scene.color_int(color), opacity=float(opacity),
                                transparent=True, depthTest=False, depthWrite=False)


def _loop(points3: np.ndarray, color) -> mg.LineLoop:
    """A closed line through the points (k x 3), drawn over the robot."""
    return mg.LineLoop(mg.PointsGeometry(np.asarray(points3, dtype=np.float32).T),
                       mg.LineBasicMaterial(color=scene.color_int(color), transparent=True,
                                            depthTest=False, depthWrite=False))


def _at_height(xy: np.ndarray, z: float) -> np.ndarray:
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    return np.column_stack([xy, np.full(len(xy), z)])


def polygon_parts(segment: PolygonSegment) -> list[tuple[str, object, object]]:
    """(sub-path, geometry or object, material or None) of a support polygon's drawing."""
    parts: list[tuple[str, object, object]] = [
        ("edge", _loop(_at_height(segment.vertices, segment.z), POLYGON_COLOR), None)]
    if len(segment.vertices) >= 3:
        k = len(segment.vertices)
        faces = np.array([[0, j, j + 1] for j in range(1, k - 1)])
        parts.append(("fill", mg.TriangularMeshGeometry(
            _at_height(segment.vertices, segment.z), faces),
            mg.MeshBasicMaterial(color=POLYGON_COLOR, opacity=POLYGON_FILL_OPACITY,
                                 transparent=True, depthWrite=False)))
    if segment.shrunk is not None:
        parts.append(("margin", _loop(_at_height(segment.shrunk, segment.z), MARGIN_COLOR),
                      None))
    return parts


def _disc(vis, radius: float, color) -> None:
    [(_sub, geom, placement)] = scene.shape_parts(scene.Shape.cylinder(radius, DISC_THICKNESS))
    vis.set_object(geom, _overlay(color, 0.9))
    vis.set_transform(placement)


def _footprint(points: np.ndarray | None) -> np.ndarray | None:
    """A surface contact's support points (frame axes) in order around their centre."""
    if points is None or len(points) < 3:
        return None
    P = np.asarray(points, dtype=float)
    c = P.mean(axis=0)
    return P[np.argsort(np.arctan2(P[:, 1] - c[1], P[:, 0] - c[0]))]


def draw_contact(vis, track: ContactTrack) -> None:
    """A contact's marker under ``vis``/marker: a triad and its footprint (surface), a flat
    disc (point)."""
    vis.delete()
    marker = vis["marker"]
    if track.type == "point":
        _disc(marker["disc"], POINT_RADIUS, CONTACT_COLOR)
    else:
        for sub, geom, color, placement in scene.triad_parts(TRIAD_SIZE):
            marker[sub].set_object(geom, _overlay(color))
            marker[sub].set_transform(placement)
        outline = _footprint(track.points)
        if outline is not None:
            marker["footprint"].set_object(_loop(outline, CONTACT_COLOR))


def draw_balance(vis, view: BalanceView) -> None:
    """Draw ``view`` under the node ``vis`` (``/meshcat/balance``), as at configuration 0."""
    vis.delete()
    for k, segment in enumerate(view.segments):
        node = vis["polygon"][str(k)]
        for sub, geom, mat in polygon_parts(segment):
            if mat is None:
                node[sub].set_object(geom)
            else:
                node[sub].set_object(geom, mat)
        node.set_property("scale", scene.SHOWN if view.segment_at[0] == k else scene.HIDDEN)
    if view.n:
        vis["com"]["sphere"].set_object(mg.Sphere(COM_RADIUS), _overlay(COM_COLOR, 0.9))
        vis["com"].set_transform(scene.as_matrix(view.com[0]))
    if view.plane is not None and view.n:
        node = vis["com_projection"]
        _disc(node[scene.NORMAL_CHILD]["disc"], PROJECTION_RADIUS, COM_COLOR)
        _disc(node[scene.WARNING_CHILD]["disc"], PROJECTION_RADIUS, WARNING_COLOR)
        scene.set_warning(node, view.near[0])
        node.set_transform(scene.as_matrix(view.projection(0)))
    for name, track in view.contacts.items():
        node = vis["contacts"][scene.node_name(name)]
        draw_contact(node, track)
        node.set_transform(track.poses[track.pose_at[0]])
        node["marker"].set_property("scale", scene.SHOWN if track.holding[0] else scene.HIDDEN)


class BalanceState:
    """What the live viewer shows of a BalanceView, to send only what changes (``at``)."""

    def __init__(self, view: BalanceView):
        self.view = view
        self.segment = view.segment_at[0] if view.n else None
        self.near = view.near[0] if view.n else False
        self.pose_at = {name: t.pose_at[0] for name, t in view.contacts.items()}
        self.holding = {name: t.holding[0] for name, t in view.contacts.items()}

    def at(self, vis, i: int) -> None:
        """Move the drawing under ``vis`` to configuration i: the CoM and its projection
        always, the rest (polygon shown, warning colour, contacts' poses and markers) only
        when it changes."""
        view = self.view
        vis["com"].set_transform(scene.as_matrix(view.com[i]))
        if view.plane is not None:
            vis["com_projection"].set_transform(scene.as_matrix(view.projection(i)))
            if view.near[i] != self.near:
                scene.set_warning(vis["com_projection"], view.near[i])
                self.near = view.near[i]
        k = view.segment_at[i]
        if k != self.segment:
            if self.segment is not None:
                vis["polygon"][str(self.segment)].set_property("scale", scene.HIDDEN)
            if k is not None:
                vis["polygon"][str(k)].set_property("scale", scene.SHOWN)
            self.segment = k
        for name, track in view.contacts.items():
            node = vis["contacts"][scene.node_name(name)]
            if track.pose_at[i] != self.pose_at[name]:
                node.set_transform(track.poses[track.pose_at[i]])
                self.pose_at[name] = track.pose_at[i]
            if track.holding[i] != self.holding[name]:
                node["marker"].set_property("scale", scene.SHOWN if track.holding[i]
                                            else scene.HIDDEN)
                self.holding[name] = track.holding[i]


def animation_series(view: BalanceView) -> dict[str, list]:
    """Path (under ``/meshcat``) -> per-configuration poses of the balance nodes that move."""
    root = scene.BALANCE
    out: dict[str, list] = {}
    if not view.n:
        return out
    out[f"{root}/com"] = [scene.as_matrix(c) for c in view.com]
    if view.plane is not None:
        out[f"{root}/com_projection"] = [scene.as_matrix(view.projection(i))
                                         for i in range(view.n)]
    for name, track in view.contacts.items():
        if track.moving:
            out[f"{root}/contacts/{scene.node_name(name)}"] = track.series()
    return out


def animation_switches(view: BalanceView) -> list[tuple[list[bool], dict]]:
    """(flags per configuration, {path: (scale when off, scale when on)}) of the balance
    nodes shown or hidden over the run: the polygons, the projection's warning colour, the
    contacts' markers."""
    root = scene.BALANCE
    out = [(view.segment_flags(k), {f"{root}/polygon/{k}": (scene.HIDDEN, scene.SHOWN)})
           for k in range(len(view.segments))]
    if view.plane is not None and view.n:
        node = f"{root}/com_projection"
        out.append((view.near, {f"{node}/{scene.NORMAL_CHILD}": (scene.SHOWN, scene.HIDDEN),
                                f"{node}/{scene.WARNING_CHILD}": (scene.HIDDEN, scene.SHOWN)}))
    for name, track in view.contacts.items():
        out.append((track.holding, {f"{root}/contacts/{scene.node_name(name)}/marker":
                                    (scene.HIDDEN, scene.SHOWN)}))
    return out


def extent(view: BalanceView) -> list[np.ndarray]:
    """World points the camera should keep in view: the polygons' corners and the CoM."""
    points = [np.array([*v, s.z]) for s in view.segments for v in s.vertices]
    if view.n:
        points += [view.com[0], view.com[-1]]
    return points
