"""Obstacles: Coal shapes placed in the world or carried by a robot frame, optionally moving.

Dimensions in metres. box: ``size`` (x, y, z) full lengths; sphere: ``radius``; cylinder and
capsule: ``radius`` and ``length`` (the straight part, along the shape's z axis); plane: the
half-space below the plane through the pose's origin with normal ``normal`` (world axes; the
solid side is opposite the normal); mesh: a file Coal reads (STL, DAE, OBJ, ...), scaled by
``scale``. An obstacle's pose is in the world, or in ``frame``'s axes when it is carried by a
robot frame (a held tool). A moving obstacle is driven like a task target: ``set_target``
sets its pose (world or frame axes) and ``feedforward`` its twist (linear, angular; world
axes, per second), which the collision rows use to anticipate its motion.
"""

from __future__ import annotations

import math
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from ..errors import WbikError

SHAPES = ("box", "sphere", "cylinder", "capsule", "plane", "mesh")


def _positive(value, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise WbikError(f"{what} must be a number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise WbikError(f"{what} must be a positive number of metres, got {value!r}")
    return v


class Obstacle:
    """One obstacle. ``pose``: SE3 (world, or ``frame``'s axes when ``frame`` is given)."""

    def __init__(self, name: str, shape: str, pose: pin.SE3 | None = None, *,
                 size=None, radius=None, length=None, normal=(0.0, 0.0, 1.0),
                 file: str | None = None, scale=(1.0, 1.0, 1.0), frame: str | None = None):
        if shape not in SHAPES:
            raise WbikError(f"unknown obstacle shape {shape!r}; valid: {', '.join(SHAPES)}")
        self.name, self.shape, self.frame = name, shape, frame
        self.size = self.radius = self.length = None
        self.normal, self.file = None, None
        self.scale = np.ones(3)
        if shape == "box":
            if size is None or len(size) != 3:
                raise WbikError(f"obstacle {name!r}: a box needs size: [x, y, z]")
            self.size = tuple(_positive(s, f"obstacle {name!r} size") for s in size)
        elif shape == "sphere":
            self.radius = _positive(radius, f"obstacle {name!r} radius")
        elif shape in ("cylinder", "capsule"):
            self.radius = _positive(radius, f"obstacle {name!r} radius")
            self.length = _positive(length, f"obstacle {name!r} length")
        elif shape == "plane":
            n = np.array(normal, dtype=float).reshape(-1)
            if n.size != 3 or not np.all(np.isfinite(n)) or np.linalg.norm(n) < 1e-9:
                raise WbikError(f"obstacle {name!r}: normal must be a non-zero 3-vector")
            self.normal = n / np.linalg.norm(n)
        else:
            if not file:
                raise WbikError(f"obstacle {name!r}: a mesh needs file: PATH")
            if not Path(file).is_file():
                raise WbikError(f"obstacle {name!r}: mesh file not found: {file}")
            self.file = str(file)
            self.scale = np.array([_positive(s, f"obstacle {name!r} scale")
                                   for s in np.broadcast_to(scale, 3)])
            try:  # read now: a bad file fails before anything runs
                self._mesh = coal.MeshLoader().load(self.file, self.scale)
            except Exception as exc:  # noqa: BLE001 (Coal raises plain exceptions for bad meshes)
                reason = str(exc).rsplit("message:", 1)[-1].strip()
                raise WbikError(f"obstacle {name!r}: cannot read mesh {file}: {reason}") \
                    from None
        self.target = pin.SE3.Identity() if pose is None else pose.copy()
        self.feedforward: np.ndarray | None = None  # twist (linear, angular), world axes
        self.version = 0  # bumped by each set_target: a scene re-reads the pose

    def set_target(self, pose) -> None:
        """Move the obstacle (an SE3, or a 3-vector that keeps the orientation)."""
        if isinstance(pose, pin.SE3):
            self.target = pose.copy()
        else:
            self.target = pin.SE3(self.target.rotation, np.array(pose, dtype=float))
        self.version += 1

    def geometry(self, exact_mesh: bool = False) -> coal.CollisionGeometry:
        """The Coal shape (a mesh as its convex hull unless exact_mesh)."""
        if self.shape == "box":
            return coal.Box(*self.size)
        if self.shape == "sphere":
            return coal.Sphere(self.radius)
        if self.shape == "cylinder":
            return coal.Cylinder(self.radius, self.length)
        if self.shape == "capsule":
            return coal.Capsule(self.radius, self.length)
        if self.shape == "plane":  # n . x <= 0 in the obstacle's axes; n rotated by the pose
            return coal.Halfspace(self.target.rotation.T @ self.normal, 0.0)
        if exact_mesh:
            return self._mesh
        self._mesh.buildConvexHull(True, "Qt")
        return self._mesh.convex

    def view_shape(self) -> dict:
        """The shape as the viewer's ``show_obstacle`` takes it (a plane as a thin slab)."""
        if self.shape == "box":
            return {"type": "box", "size": list(self.size)}
        if self.shape == "sphere":
            return {"type": "sphere", "radius": self.radius}
        if self.shape in ("cylinder", "capsule"):
            return {"type": self.shape, "radius": self.radius, "length": self.length}
        if self.shape == "plane":
            return {"type": "box", "size": [2.0, 2.0, 0.002], "opacity": 0.5}
        return {"type": "mesh", "file": self.file, "scale": self.scale.tolist()}

    def view_pose(self) -> pin.SE3:
        """The drawn pose in the obstacle's reference (world or frame): a plane's slab lies
        in the plane, its z axis along the normal."""
        if self.shape != "plane":
            return self.target
        z = self.target.rotation.T @ self.normal  # normal in the obstacle's axes
        x = np.cross([0.0, 1.0, 0.0], z) if abs(z[1]) < 0.9 else np.cross(z, [1.0, 0.0, 0.0])
        x /= np.linalg.norm(x)
        R = np.column_stack([x, np.cross(z, x), z])
        return self.target * pin.SE3(R, np.array([0.0, 0.0, -0.001]))

    def __repr__(self) -> str:
        return f"Obstacle({self.name!r}, {self.shape!r}, frame={self.frame!r})"
