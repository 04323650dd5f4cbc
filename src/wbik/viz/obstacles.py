"""A run's collision scene as the viewer draws it: obstacle shapes, their poses per recorded
configuration, and which obstacles and robot geometries were within the influence distance."""

from __future__ import annotations

import numpy as np

from .scene import Shape, as_shape

PLANE_SIZE = 4.0  # m, the side of the slab drawn for a plane
PLANE_OPACITY = 0.35


def obstacle_shape(obstacle) -> Shape:
    """The drawn shape of a wbik.collision Obstacle (a plane as a large thin translucent
    slab)."""
    if obstacle.shape == "plane":
        return Shape.box((PLANE_SIZE, PLANE_SIZE, 0.002), opacity=PLANE_OPACITY)
    return as_shape(obstacle.view_shape())


def _view_offset(obstacle) -> np.ndarray:
    """The drawn shape's placement in the obstacle geometry's frame (a plane's slab lies in
    the plane; identity for the other shapes)."""
    return (obstacle.target.inverse() * obstacle.view_pose()).homogeneous


def collision_view(scene, log=None) -> dict:
    """What ``record_html`` and ``live`` take to draw a collision scene's obstacles:
    ``{"obstacles": {name: (shape, pose or [pose per q])}, "near": {name: [bool per q]},
    "near_geometries": {robot geometry name: [bool per q]}}``.

    ``scene`` is a wbik.collision.CollisionScene (or None: nothing to draw), ``log`` the run's
    CollisionLog (``RunRecord.collision``): with it the obstacles are placed per recorded q
    (moving ones move) and flagged near at each q where a pair involving them is within the
    influence distance (``log.near``); a robot geometry is flagged when it is in such a pair
    (with another robot geometry or an obstacle). Without a log, each obstacle is drawn once at
    its current pose (a frame-carried one relative to the world origin) and nothing is near.
    """
    out = {"obstacles": {}, "near": {}, "near_geometries": {}}
    if scene is None:
        return out
    for obstacle, _index in scene.obstacle_geometries():
        shape = obstacle_shape(obstacle)
        offset = _view_offset(obstacle)
        placements = (log.obstacles.get(obstacle.name) if log is not None else None)
        if placements:
            poses = [np.asarray(T, dtype=float) @ offset for T in placements]
            fixed = all(np.allclose(T, poses[0]) for T in poses)
            out["obstacles"][obstacle.name] = (shape, poses[0] if fixed else poses)
        else:
            out["obstacles"][obstacle.name] = (shape, obstacle.view_pose().homogeneous)
    if log is None or not log.near:
        return out
    names = list(scene.names)
    geometry_of = {scene.pair_names[k]: pair for k, pair in enumerate(scene.pairs)}
    obstacle_at = {index: obstacle.name for obstacle, index in scene.obstacle_geometries()}
    n = len(log.near)
    for name in obstacle_at.values():
        out["near"][name] = [False] * n
    for i, pairs in enumerate(log.near):
        for pair in pairs:
            if pair not in geometry_of:
                continue
            for g in geometry_of[pair]:
                if g in obstacle_at:
                    out["near"][obstacle_at[g]][i] = True
                else:
                    out["near_geometries"].setdefault(names[g], [False] * n)[i] = True
    return out
