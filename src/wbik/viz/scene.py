"""Scene pieces shared by the live viewer and the HTML recorder: poses, shapes, markers, camera.

Meshcat paths used (under ``/meshcat``): ``pinocchio/visuals`` and ``pinocchio/collisions``
(Pinocchio's MeshcatVisualizer), ``targets/<name>``, ``obstacles/<name>`` and ``balance``
(the support polygon, the CoM and the contacts: see ``wbik.viz.balance``) (ours). An
obstacle node holds two copies of its shape, ``normal`` and ``warning`` (the warning colour);
one of them is shown at a time, the other has scale 0 (``set_warning``). A robot collision
geometry node may get a ``warning`` child the same way (``WARNING_CHILD``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import meshcat.geometry as mg
import numpy as np
import pinocchio as pin

from ..errors import WbikError

ROOT = "pinocchio"
TARGETS = "targets"
OBSTACLES = "obstacles"
BALANCE = "balance"

TARGET_COLOR = 0xFF8C00  # points: dark orange
OBSTACLE_COLOR = 0xB0B0B0
WARNING_COLOR = 0xE8200C  # an obstacle or collision geometry within the influence distance
WARNING_RGBA = (0.91, 0.13, 0.05, 0.6)
NORMAL_CHILD, WARNING_CHILD = "normal", "warning"
SHOWN, HIDDEN = [1.0, 1.0, 1.0], [0.0, 0.0, 0.0]  # scales of the shown and the hidden copy
COLLISION_RGBA = (1.0, 0.45, 0.1, 0.35)  # collision geometry drawn over the visuals
VERTICAL_FOV = 75.0  # deg, Meshcat's default PerspectiveCamera
VIEW_DIRECTION = np.array([1.0, 0.75, 0.45])  # camera sits front-left-above the robot


def node_name(name: str) -> str:
    """A name usable as one Meshcat path element (no slash)."""
    clean = str(name).strip().replace("/", "_")
    if not clean:
        raise WbikError("a scene object needs a non-empty name")
    return clean


# ---- poses ------------------------------------------------------------------------------------
def as_matrix(pose) -> np.ndarray:
    """4x4 homogeneous matrix of an SE3, a 4x4 matrix, (position, quat_wxyz), a 3-vector
    (a pure translation) or None (identity)."""
    if pose is None:
        return np.eye(4)
    if isinstance(pose, pin.SE3):
        return pose.homogeneous
    if isinstance(pose, tuple) and len(pose) == 2:
        from ..tasks.frame import as_pose

        return as_pose(pose).homogeneous
    m = np.asarray(pose, dtype=float)
    if m.shape == (3,):
        out = np.eye(4)
        out[:3, 3] = m
        return out
    if m.shape == (4, 4):
        return m.copy()
    raise WbikError(f"a pose is an SE3, a 4x4 matrix, (position, quat_wxyz) or a 3-vector; "
                    f"got an array of shape {m.shape}")


def is_point(target) -> bool:
    """True for a 3-vector target (drawn as a sphere), False for a pose (drawn as a triad)."""
    if isinstance(target, (pin.SE3, tuple)):
        return False
    return np.asarray(target, dtype=float).shape == (3,)


def _is_single_target(value) -> bool:
    if isinstance(value, pin.SE3):
        return True
    if isinstance(value, tuple) and len(value) == 2 and np.shape(value[1]) == (4,):
        return True  # (position, quat_wxyz)
    try:
        return np.asarray(value, dtype=float).shape in {(3,), (4, 4)}
    except (TypeError, ValueError):
        return False


def target_series(value, n: int) -> list | None:
    """The per-configuration targets when ``value`` is a sequence of n targets (a moving
    target, entry i at the time of configuration i), else None (one fixed target)."""
    if _is_single_target(value) or not isinstance(value, (list, tuple)) or len(value) != n:
        return None
    if not all(_is_single_target(v) for v in value):
        return None
    return list(value)


def first_target(value):
    """A fixed target, or the first of a series."""
    return value if _is_single_target(value) else value[0]


def decompose(T: np.ndarray) -> tuple[list[float], list[float], list[float]]:
    """Position, quaternion (x, y, z, w) and scale of a scaled rigid transform, split the way
    three.js ``Matrix4.decompose`` splits it (a mirror flips the sign of the x scale).

    Animation tracks must use this split: Meshcat's own ``Animation.set_transform`` drops the
    scale, which breaks mirrored meshes (TALOS has meshScale (1, -1, 1)).
    """
    A = np.asarray(T, dtype=float)[:3, :3]
    scale = np.linalg.norm(A, axis=0)
    if np.linalg.det(A) < 0:
        scale[0] = -scale[0]
    R = A / scale
    x, y, z, w = pin.Quaternion(R).normalized().coeffs()
    return list(map(float, T[:3, 3])), [float(x), float(y), float(z), float(w)], \
        list(map(float, scale))


# ---- shapes -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Shape:
    """An obstacle or marker shape. ``kind`` is box, sphere, cylinder, capsule or mesh.

    box: ``size`` (x, y, z) full lengths; sphere: ``radius``; cylinder and capsule: ``radius``
    and ``length`` (of the straight part, along the shape's z axis); mesh: ``file`` (STL, OBJ
    or DAE read by the browser; other formats Coal reads are sent as triangles) scaled by
    ``scale``. ``color`` is 0xRRGGBB or (r, g, b) in 0..1; ``opacity`` below 1 makes it
    translucent.
    """

    kind: str
    size: tuple[float, float, float] | None = None
    radius: float | None = None
    length: float | None = None
    color: int | tuple = OBSTACLE_COLOR
    opacity: float = 1.0
    file: str | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    extra: dict = field(default_factory=dict, compare=False, repr=False)

    @classmethod
    def box(cls, size, **kw) -> Shape:
        return cls("box", size=tuple(float(s) for s in size), **kw)

    @classmethod
    def sphere(cls, radius, **kw) -> Shape:
        return cls("sphere", radius=float(radius), **kw)

    @classmethod
    def cylinder(cls, radius, length, **kw) -> Shape:
        return cls("cylinder", radius=float(radius), length=float(length), **kw)

    @classmethod
    def capsule(cls, radius, length, **kw) -> Shape:
        return cls("capsule", radius=float(radius), length=float(length), **kw)

    @classmethod
    def mesh(cls, file, scale=(1.0, 1.0, 1.0), **kw) -> Shape:
        return cls("mesh", file=str(file),
                   scale=tuple(float(s) for s in np.broadcast_to(scale, 3)), **kw)


def as_shape(spec) -> Shape:
    """A Shape from a Shape or a dict such as ``{"type": "box", "size": [0.2, 0.2, 0.4]}``,
    ``{"type": "sphere", "radius": 0.1}``, ``{"type": "capsule", "radius": 0.05,
    "length": 0.3}``, ``{"type": "mesh", "file": "part.stl", "scale": [1, 1, 1]}`` (optional
    ``color``, ``opacity``)."""
    if isinstance(spec, Shape):
        shape = spec
    elif isinstance(spec, dict):
        d = dict(spec)
        kind = str(d.pop("type", d.pop("kind", ""))).lower()
        kw = {k: d.pop(k) for k in ("color", "opacity") if k in d}
        try:
            if kind == "box":
                shape = Shape.box(d.pop("size"), **kw)
            elif kind == "sphere":
                shape = Shape.sphere(d.pop("radius"), **kw)
            elif kind in ("cylinder", "capsule"):
                shape = getattr(Shape, kind)(d.pop("radius"), d.pop("length"), **kw)
            elif kind == "mesh":
                shape = Shape.mesh(d.pop("file"), d.pop("scale", (1.0, 1.0, 1.0)), **kw)
            else:
                raise WbikError(f"unknown shape type {kind!r}: use box, sphere, cylinder, "
                                "capsule or mesh")
        except KeyError as exc:
            raise WbikError(f"a {kind} shape needs {exc.args[0]!r}") from None
        if d:
            raise WbikError(f"unknown keys for a {kind} shape: {sorted(d)}")
    else:
        raise WbikError(f"a shape is a wbik.viz.Shape or a dict, not {type(spec).__name__}")
    if shape.kind == "mesh" and not (shape.file and Path(shape.file).is_file()):
        raise WbikError(f"mesh file not found: {shape.file}")
    dims = [shape.radius, shape.length, *(shape.size or ()),
            *(shape.scale if shape.kind == "mesh" else ())]
    if shape.kind == "box" and (shape.size is None or len(shape.size) != 3):
        raise WbikError("a box needs size = (x, y, z)")
    if any(v is not None and not (math.isfinite(v) and v > 0) for v in dims):
        raise WbikError(f"shape dimensions must be positive: {shape}")
    return shape


def color_int(color) -> int:
    if isinstance(color, (int, np.integer)):
        return int(color)
    r, g, b = (min(1.0, max(0.0, float(c))) for c in list(color)[:3])
    return (int(r * 255) << 16) | (int(g * 255) << 8) | int(b * 255)


def material(color, opacity: float = 1.0) -> mg.MeshLambertMaterial:
    opacity = float(opacity)
    return mg.MeshLambertMaterial(color=color_int(color), opacity=opacity,
                                  transparent=opacity < 1.0)


_Y_TO_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])  # three.js
# cylinders run along y; ours run along z


def _translation(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def shape_parts(shape: Shape) -> list[tuple[str, mg.Geometry, np.ndarray]]:
    """(sub-path, geometry, placement in the shape's frame) of each piece of a shape."""
    if shape.kind == "box":
        return [("box", mg.Box(list(shape.size)), np.eye(4))]
    if shape.kind == "sphere":
        return [("sphere", mg.Sphere(shape.radius), np.eye(4))]
    if shape.kind == "mesh":
        return [("mesh", mesh_geometry(shape.file), np.diag([*shape.scale, 1.0]))]
    body = ("cylinder", mg.Cylinder(shape.length, shape.radius), _Y_TO_Z)
    if shape.kind == "cylinder":
        return [body]
    half = shape.length / 2
    return [body, ("cap_top", mg.Sphere(shape.radius), _translation([0, 0, half])),
            ("cap_bottom", mg.Sphere(shape.radius), _translation([0, 0, -half]))]


def mesh_geometry(file: str) -> mg.Geometry:
    """A mesh file as Meshcat geometry: STL files as they are (the browser parses them), OBJ
    and DAE files read by wbik (``wbik.viz.meshes``: the browser would merge their
    sub-meshes, which fails for some files; as they are when wbik cannot read them), any
    other format Coal reads as its triangles."""
    from . import meshes

    suffix = Path(file).suffix.lower()
    readers = {".stl": mg.StlMeshGeometry, ".obj": mg.ObjMeshGeometry,
               ".dae": mg.DaeMeshGeometry}
    try:
        geometry = meshes.file_geometry(file)
        if geometry is not None:
            return geometry
        if suffix in readers:
            return readers[suffix].from_file(file)
        import coal

        mesh = coal.MeshLoader().load(str(file), np.ones(3))
        vertices = np.array(mesh.vertices(), dtype=float)
        faces = np.array([[t[0], t[1], t[2]] for t in
                          (mesh.tri_indices(i) for i in range(mesh.num_tris))], dtype=int)
        return mg.TriangularMeshGeometry(vertices, faces)
    except Exception as exc:  # noqa: BLE001 (readers raise anything for a bad file)
        raise WbikError(f"cannot draw mesh {file}: {exc}") from None


def triad_parts(size: float) -> list[tuple[str, mg.Geometry, int, np.ndarray]]:
    """Three coloured bars (x red, y green, z blue) of length ``size`` from the origin."""
    w = max(size * 0.06, 0.002)
    parts = []
    for axis, (name, color) in enumerate([("x", 0xE02020), ("y", 0x20B020), ("z", 0x2050E0)]):
        dims = [w, w, w]
        dims[axis] = size
        centre = np.zeros(3)
        centre[axis] = size / 2
        parts.append((name, mg.Box(dims), color, _translation(centre)))
    return parts


def draw_shape(vis, shape: Shape) -> None:
    """Put the pieces of ``shape`` under the Meshcat node ``vis`` (its pose set apart)."""
    vis.delete()
    mat = material(shape.color, shape.opacity)
    for sub, geom, placement in shape_parts(shape):
        vis[sub].set_object(geom, mat)
        vis[sub].set_transform(placement)


def draw_obstacle(vis, shape: Shape, warning_color=WARNING_COLOR) -> None:
    """An obstacle under the node ``vis``: its shape (``normal``, shown) and a copy in the
    warning colour (``warning``, hidden by scale 0)."""
    vis.delete()
    draw_shape(vis[NORMAL_CHILD], shape)
    draw_shape(vis[WARNING_CHILD], replace(shape, color=warning_color,
                                           opacity=max(shape.opacity, 0.6)))
    set_warning(vis, False)


def set_warning(vis, on: bool) -> None:
    """Show the warning copy of the obstacle under ``vis`` (True) or its normal look."""
    vis[NORMAL_CHILD].set_property("scale", HIDDEN if on else SHOWN)
    vis[WARNING_CHILD].set_property("scale", SHOWN if on else HIDDEN)


def draw_target(vis, target, size: float = 0.1, color=TARGET_COLOR) -> None:
    """A frame triad for a pose, a sphere for a point, under the node ``vis``."""
    vis.delete()
    if is_point(target):
        vis["point"].set_object(mg.Sphere(size * 0.25), material(color, 0.85))
    else:
        for sub, geom, c, placement in triad_parts(size):
            vis[sub].set_object(geom, material(c))
            vis[sub].set_transform(placement)
        vis["origin"].set_object(mg.Sphere(size * 0.08), material(color))
    vis.set_transform(as_matrix(target))


# ---- camera -----------------------------------------------------------------------------------
def geometry_points(model: pin.Model, geom_model: pin.GeometryModel | None, qs,
                    extra_points=()) -> np.ndarray:
    """World points around the robot at q (the corners of each mesh's box where known, else
    the joint origins); ``qs`` is one configuration or a list of them."""
    qs = np.atleast_2d(np.asarray(qs, dtype=float))
    points = [np.asarray(p, dtype=float).reshape(3) for p in extra_points]
    for q in qs:
        points.extend(_geometry_points(model, geom_model, q))
    return np.array(points)


def _geometry_points(model, geom_model, q) -> list[np.ndarray]:
    import coal

    data = model.createData()
    pin.forwardKinematics(model, data, q)
    points = []
    if geom_model is not None and geom_model.ngeoms:
        gdata = pin.GeometryData(geom_model)
        pin.updateGeometryPlacements(model, data, geom_model, gdata)
        for i, obj in enumerate(geom_model.geometryObjects):
            M = gdata.oMg[i]
            corners = np.zeros((1, 3))
            try:
                obj.geometry.computeLocalAABB()
                lo = np.array(obj.geometry.aabb_local.min_)
                hi = np.array(obj.geometry.aabb_local.max_)
                if np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi >= lo):
                    corners = np.array([[x, y, z] for x in (lo[0], hi[0])
                                        for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
                    # a mesh's BVH was loaded with meshScale applied already; a primitive
                    # is drawn at its size times meshScale
                    if not isinstance(obj.geometry, coal.BVHModelBase):
                        corners = corners * np.asarray(obj.meshScale)
            except (AttributeError, RuntimeError):
                pass
            points.extend(M.rotation @ c + M.translation for c in corners)
    else:
        points.extend(np.array(data.oMi[j].translation) for j in range(model.njoints))
    return points


def camera_for(points: np.ndarray, direction=VIEW_DIRECTION, aspect: float = 4 / 3,
               margin: float = 1.1) -> tuple[np.ndarray, np.ndarray]:
    """(target, eye): looking from ``direction`` at the centre of the points' box, from the
    nearest distance at which every point is inside the view (vertical field of view
    VERTICAL_FOV, width ``aspect`` x height), times ``margin``."""
    P = np.atleast_2d(np.asarray(points, dtype=float))
    target = (P.min(axis=0) + P.max(axis=0)) / 2
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    forward = -d
    right = np.cross(forward, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-9:  # looking straight down or up
        right = np.array([0.0, -1.0, 0.0]) if forward[2] < 0 else np.array([0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    tan_v = math.tan(math.radians(VERTICAL_FOV) / 2)
    tan_h = tan_v * aspect
    C = P - target
    depth = C @ forward  # along the view, beyond the target
    need = np.concatenate([np.abs(C @ up) / tan_v - depth, np.abs(C @ right) / tan_h - depth])
    distance = max(float(need.max()) * margin, 0.2)
    return target, target + distance * d


def set_camera(vis, target, eye) -> None:
    """Look from ``eye`` at ``target`` (world coordinates, z up).

    The orbit controls of this Meshcat version always look at the origin of the three.js
    scene (there is no "set target" command), and moving ``/Cameras/default`` moves the eye
    but not what it looks at. So the content is shifted instead: ``/meshcat`` (the robot,
    targets, obstacles), ``/Grid`` and ``/Axes`` are translated by -target, the camera is
    placed at eye - target (in its parent's y-up axes), and the mouse orbits about the target.
    """
    target = np.asarray(target, dtype=float)
    offset = np.asarray(eye, dtype=float) - target
    shift = _translation(-target)
    for path in ("/meshcat", "/Grid", "/Axes"):
        vis[path].set_transform(shift)
    vis["/Cameras/default"].set_transform(np.eye(4))
    vis["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(offset[0]), float(offset[2]), float(-offset[1])])
