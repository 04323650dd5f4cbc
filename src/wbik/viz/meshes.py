"""Mesh files (COLLADA .dae, Wavefront .obj) read on wbik's side and sent to Meshcat as
ready-made three.js buffers, so that the page builds them without merging anything.

Meshcat's page parses a .dae or .obj file itself and then merges its sub-meshes into one
geometry. That merge fails when the sub-meshes do not all have the same attributes (some
with texture coordinates, some without: the object is never built, the console says
``mergeBufferGeometries() failed``), and a sub-mesh with two materials ends up as a material
slot holding a list, which three.js does not draw. Here the file is read with trimesh
(pycollada for COLLADA), every sub-mesh is placed by its node's transform, and the object is
sent as one indexed ``BufferGeometry`` whose attributes are the same over all of it (normals
everywhere, texture coordinates everywhere when any sub-mesh has a texture) with one draw
group and one flat material per sub-mesh.

What is read is checked against Coal's own copy of the mesh (the geometry object's BVH, which
Pinocchio loaded from the same file): when the boxes differ, or the file cannot be read, the
caller falls back to Meshcat's own loader. Read files are cached (path, size and modification
time), so robots sharing meshes read each file once per process.
"""

from __future__ import annotations

import io
import logging
import threading
from collections import OrderedDict
from dataclasses import dataclass, replace
from pathlib import Path

import meshcat.geometry as mg
import numpy as np

log = logging.getLogger(__name__)

CONVERTED = (".dae", ".obj")  # what Meshcat's page would merge; STL has no sub-meshes
CACHE_BYTES = 256 * 2**20  # arrays kept for files read before (least recently used go)
DOUBLE_SIDE = 2  # three.js DoubleSide
REPEAT_WRAPPING = 1000  # three.js RepeatWrapping (COLLADA texture coordinates repeat)


# ---- what a file holds --------------------------------------------------------------------
@dataclass(frozen=True)
class Look:
    """A sub-mesh's material as read from the file: RGBA in 0..1, emissive RGB, shininess,
    and an encoded texture image (bytes, MIME type) or None."""

    rgba: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    emissive: tuple[float, float, float] = (0.0, 0.0, 0.0)
    shininess: float = 30.0
    texture: tuple[bytes, str] | None = None


@dataclass(frozen=True)
class MeshData:
    """One file's triangles in the file's frame: float32 positions and normals (n x 3),
    texture coordinates (n x 2, or None), uint32 triangles (m x 3), and per sub-mesh its first
    triangle, its triangle count and its look (index into ``looks``)."""

    positions: np.ndarray
    normals: np.ndarray
    uv: np.ndarray | None
    triangles: np.ndarray
    groups: tuple[tuple[int, int, int], ...]
    looks: tuple[Look, ...]

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.positions, self.normals, self.triangles)
                   if a is not None) + (0 if self.uv is None else self.uv.nbytes) + sum(
            len(look.texture[0]) for look in self.looks if look.texture is not None)

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        return self.positions.min(axis=0).astype(float), self.positions.max(axis=0).astype(float)


def convertible(path: str | None) -> bool:
    """True for a mesh file that wbik reads itself (.dae, .obj) rather than the page."""
    return bool(path) and Path(path).suffix.lower() in CONVERTED and Path(path).is_file()


class _Cache:
    """Least recently used MeshData per (file, size, mtime, with_looks), within a byte budget."""

    def __init__(self, budget: int):
        self.budget = budget
        self.items: OrderedDict = OrderedDict()
        self.lock = threading.Lock()

    def get(self, key):
        """(True, value) for a key seen before (value None: the file could not be read),
        else (False, None)."""
        with self.lock:
            if key in self.items:
                self.items.move_to_end(key)
                return True, self.items[key]
        return False, None

    def put(self, key, value) -> None:
        with self.lock:
            self.items[key] = value
            self.items.move_to_end(key)
            total = sum(v.nbytes for v in self.items.values() if v is not None)
            while total > self.budget and len(self.items) > 1:
                _, old = self.items.popitem(last=False)
                total -= old.nbytes if old is not None else 0

    def clear(self) -> None:
        with self.lock:
            self.items.clear()


_CACHE = _Cache(CACHE_BYTES)


def read_mesh(path: str | Path, looks: bool = True) -> MeshData | None:
    """The triangles of a .dae or .obj file (None when it cannot be read or holds none), with
    each sub-mesh's material when ``looks`` (only COLLADA files: for OBJ files Pinocchio's
    viewer uses the URDF colour, and so does wbik). Cached per file."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        return None
    looks = looks and p.suffix.lower() == ".dae"
    key = (str(p.resolve()), st.st_size, st.st_mtime_ns, looks)
    seen, hit = _CACHE.get(key)
    if seen:
        return hit
    try:
        data = _read(p, looks)
    except Exception as exc:  # noqa: BLE001 (readers raise anything for an odd file)
        log.debug("cannot read %s with trimesh: %s", p, exc)
        data = None
    _CACHE.put(key, data)
    return data


def _read(path: Path, with_looks: bool) -> MeshData | None:
    import trimesh

    scene = trimesh.load(str(path), force="scene", process=False)
    positions, normals, uvs, triangles, groups, looks = [], [], [], [], [], []
    look_index: dict[Look, int] = {}
    encoded: dict[int, tuple[bytes, str] | None] = {}  # a texture shared by sub-meshes: once
    textured = False
    count = 0
    for node in scene.graph.nodes_geometry:
        T, name = scene.graph[node]
        mesh = scene.geometry.get(name)
        if not isinstance(mesh, trimesh.Trimesh) or not len(mesh.faces):
            continue
        T = np.asarray(T, dtype=float)
        V = np.asarray(mesh.vertices, dtype=float) @ T[:3, :3].T + T[:3, 3]
        N = np.asarray(mesh.vertex_normals, dtype=float) @ np.linalg.inv(T[:3, :3])
        N /= np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-12)
        look = _look(mesh.visual, encoded) if with_looks else Look()
        uv = getattr(mesh.visual, "uv", None)
        uv = None if uv is None or len(uv) != len(V) or look.texture is None else uv
        if uv is None and look.texture is not None:
            look = replace(look, texture=None)  # a texture without coordinates: its colour
        textured = textured or uv is not None
        k = look_index.setdefault(look, len(looks))
        if k == len(looks):
            looks.append(look)
        first = sum(len(t) for t in triangles)
        triangles.append(np.asarray(mesh.faces, dtype=np.int64) + count)
        groups.append((first, len(mesh.faces), k))
        positions.append(V)
        normals.append(N)
        uvs.append(uv)
        count += len(V)
    if not positions:
        return None
    uv = None
    if textured:
        uv = np.concatenate([u if u is not None else np.zeros((len(v), 2))
                             for u, v in zip(uvs, positions)]).astype(np.float32)
    return MeshData(np.concatenate(positions).astype(np.float32),
                    np.concatenate(normals).astype(np.float32), uv,
                    np.concatenate(triangles).astype(np.uint32), tuple(groups), tuple(looks))


def _look(visual, encoded: dict) -> Look:
    """A trimesh visual's material as a Look (COLLADA's diffuse colour or texture, emission,
    shininess); the default look when the file binds none. ``encoded`` keeps the textures
    already encoded (by image id)."""
    material = getattr(visual, "material", None)
    if material is None:
        return Look()
    rgba = getattr(material, "baseColorFactor", None)
    if rgba is None:
        rgba = getattr(material, "diffuse", None)
    rgba = (1.0, 1.0, 1.0, 1.0) if rgba is None else tuple(
        float(c) / 255.0 for c in np.asarray(rgba).reshape(-1)[:4])
    if len(rgba) == 3:
        rgba = (*rgba, 1.0)
    emissive = getattr(material, "emissiveFactor", None)
    emissive = (0.0, 0.0, 0.0) if emissive is None else tuple(
        float(min(1.0, max(0.0, c))) for c in np.asarray(emissive, dtype=float).reshape(3))
    roughness = getattr(material, "roughnessFactor", None)
    shininess = 30.0 if not roughness else float(np.clip(2.0 / roughness**2 - 2.0, 0, 1000))
    image = getattr(material, "baseColorTexture", None)
    if image is None:
        image = getattr(material, "image", None)
    texture = None
    if image is not None:
        if id(image) not in encoded:
            encoded[id(image)] = _encode(image)
        texture = encoded[id(image)]
    return Look(rgba, emissive, shininess, texture)


def _encode(image) -> tuple[bytes, str] | None:
    """A PIL image as (bytes, MIME type): JPEG stays JPEG (no alpha), anything else PNG."""
    try:
        buf = io.BytesIO()
        if (image.format or "").upper() in ("JPEG", "JPG") and image.mode in ("RGB", "L"):
            image.save(buf, format="JPEG", quality=92)
            return buf.getvalue(), "image/jpeg"
        image.save(buf, format="PNG")
        return buf.getvalue(), "image/png"
    except Exception as exc:  # noqa: BLE001
        log.debug("cannot encode a texture: %s", exc)
        return None


# ---- checked against Coal --------------------------------------------------------------------
def matches_coal(data: MeshData, geometry_object) -> bool:
    """True when ``data`` (the file's triangles) scaled by the object's meshScale spans the box
    of the Coal geometry that Pinocchio loaded from the same file (or when there is no BVH to
    compare with)."""
    import coal

    geom = geometry_object.geometry
    if not isinstance(geom, coal.BVHModelBase) or geom.num_vertices == 0:
        return True
    geom.computeLocalAABB()
    lo, hi = np.array(geom.aabb_local.min_), np.array(geom.aabb_local.max_)
    s = np.asarray(geometry_object.meshScale, dtype=float)
    a, b = data.box()
    mine_lo, mine_hi = np.minimum(a * s, b * s), np.maximum(a * s, b * s)
    tol = 1e-6 + 1e-5 * float(np.max(hi - lo))
    return bool(np.all(np.abs(mine_lo - lo) <= tol) and np.all(np.abs(mine_hi - hi) <= tol))


# ---- to Meshcat ------------------------------------------------------------------------------
class BufferGeometry(mg.Geometry):
    """An indexed three.js BufferGeometry: positions, normals, optional texture coordinates,
    optional draw groups (first index, index count, material index)."""

    def __init__(self, positions, normals, triangles, uv=None, groups=()):
        super().__init__()
        self.positions = np.asarray(positions, dtype=np.float32)
        self.normals = np.asarray(normals, dtype=np.float32)
        self.triangles = np.asarray(triangles, dtype=np.uint32)
        self.uv = None if uv is None else np.asarray(uv, dtype=np.float32)
        self.groups = list(groups)

    def lower(self, object_data):
        attributes = {"position": mg.pack_numpy_array(self.positions.T),
                      "normal": mg.pack_numpy_array(self.normals.T)}
        if self.uv is not None:
            attributes["uv"] = mg.pack_numpy_array(self.uv.T)
        data = {"attributes": attributes, "index": mg.pack_numpy_array(self.triangles.T)}
        if self.groups:
            data["groups"] = [{"start": int(3 * first), "count": int(3 * n),
                               "materialIndex": int(k)} for first, n, k in self.groups]
        return {"uuid": self.uuid, "type": "BufferGeometry", "data": data}


class _Image(mg.Image):
    def __init__(self, data: bytes, mime: str):
        super().__init__()
        self.data, self.mime = data, mime

    def lower(self, object_data):
        import base64

        return {"uuid": self.uuid,
                "url": f"data:{self.mime};base64," + base64.b64encode(self.data).decode("ascii")}


class MultiMaterialMesh(mg.Mesh):
    """A three.js Mesh whose material is a flat list, one per draw group of its geometry."""

    def __init__(self, geometry: BufferGeometry, materials: list[mg.Material]):
        super().__init__(geometry, materials[0])
        self.materials = list(materials)

    def lower(self):
        data = {"metadata": {"version": 4.5, "type": "Object"}, "geometries": [],
                "materials": [],
                "object": {"uuid": self.uuid, "type": "Mesh", "geometry": self.geometry.uuid,
                           "material": [m.uuid for m in self.materials],
                           "matrix": list(self.geometry.intrinsic_transform().flatten())}}
        self.geometry.lower_in_object(data)
        for m in self.materials:
            m.lower_in_object(data)
        return data


def phong(look: Look) -> mg.MeshPhongMaterial:
    """A Meshcat Phong material for a Look (double-sided, as Meshcat's own materials)."""
    from .scene import color_int

    r, g, b, a = look.rgba
    extra = {"shininess": look.shininess, "specular": 0x111111}
    if any(look.emissive):
        extra["emissive"] = color_int(look.emissive)
    texture = None
    if look.texture is not None:
        texture = mg.ImageTexture(_Image(*look.texture), wrap=[REPEAT_WRAPPING] * 2)
    return mg.MeshPhongMaterial(color=color_int((r, g, b)), opacity=a, transparent=a < 1.0,
                                map=texture, side=DOUBLE_SIDE, **extra)


def looks_mesh(data: MeshData) -> mg.Mesh:
    """The file as one Meshcat object drawn with its own materials (one per sub-mesh)."""
    geometry = BufferGeometry(data.positions, data.normals, data.triangles, data.uv,
                              data.groups)
    return MultiMaterialMesh(geometry, [phong(look) for look in data.looks])


def plain_geometry(data: MeshData) -> BufferGeometry:
    """The file's triangles as one geometry (no groups, no texture coordinates), for one
    material over all of it."""
    return BufferGeometry(data.positions, data.normals, data.triangles)


def file_geometry(path: str | Path) -> BufferGeometry | None:
    """A .dae or .obj file as one plain geometry, or None when it cannot be read."""
    data = read_mesh(path, looks=False) if convertible(str(path)) else None
    return None if data is None else plain_geometry(data)
