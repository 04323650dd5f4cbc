"""Shared fixtures: robots are loaded once per session (meshes make loading take ~0.5 s)."""

from __future__ import annotations

import signal

import coal
import numpy as np
import pinocchio as pin
import pytest

import wbik

# A suite started in the background by a shell without job control (`pytest &` in a script)
# inherits SIGINT ignored, and so would every process it starts; the tests of Ctrl-C need it
# delivered. (A handler, unlike "ignored", is reset to the default in a child at exec.)
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def robots():
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = wbik.load_robot(name)
        return cache[name]

    return get


def random_configuration(robot: wbik.Robot, rng: np.random.Generator) -> np.ndarray:
    """Uniform inside the joint limits; a random floating-base pose near the origin."""
    q = robot.q0
    q[robot.limited_q] = rng.uniform(robot.lower, robot.upper)
    if robot.floating_base:
        q[:3] = rng.uniform(-0.5, 0.5, 3)
        q[3:7] = pin.Quaternion(pin.exp3(rng.uniform(-1, 1, 3))).coeffs()  # x y z w
    return q


def hull_geometry(robot):
    """The robot's collision geometry with each mesh replaced by its convex hull (Coal), or
    kept where Coal cannot build one (as wbik does)."""
    geometry = robot.collision_model.copy()
    geometry.removeAllCollisionPairs()
    for g in geometry.geometryObjects:
        if isinstance(g.geometry, coal.BVHModelBase):
            try:
                g.geometry.buildConvexHull(True, "Qt")
            except RuntimeError:
                continue
            g.geometry = g.geometry.convex
    return geometry


def self_distances(robot, qs, pair_names):
    """Per q: every named self-collision pair's distance (n_q x n_pairs), plain Pinocchio."""
    geometry = hull_geometry(robot)
    names = [g.name for g in geometry.geometryObjects]
    for name in pair_names:
        a, b = name.split("/")
        geometry.addCollisionPair(pin.CollisionPair(names.index(a), names.index(b)))
    data, gdata = robot.model.createData(), pin.GeometryData(geometry)
    out = []
    for q in qs:
        pin.updateGeometryPlacements(robot.model, data, geometry, gdata, q)
        pin.computeDistances(geometry, gdata)
        out.append([r.min_distance for r in gdata.distanceResults])
    return np.array(out)


def run_under_limits(robot, tasks, scene, dt, gain, ticks, solver):
    """The configurations of a run of these tasks under the limits (and collision avoidance
    with this scene and gain, when scene is not None), one per tick, the start included."""
    constraints = [wbik.ConfigurationLimit(robot), wbik.VelocityLimit(robot)]
    if scene is not None:
        constraints.append(wbik.CollisionAvoidance(scene, gain))
    solver = solver(wbik.Stack(robot.nv, tasks, constraints))
    conf = wbik.Configuration(robot)
    qs = [conf.q.copy()]
    for _ in range(ticks):
        solver.step(conf, dt)
        assert solver.report.ok, solver.report.status
        qs.append(conf.q.copy())
    return np.array(qs)
