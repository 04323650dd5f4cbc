"""Offline replays: one self-contained HTML file with Meshcat's animation controls."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin
from meshcat.animation import Animation

from ..files import write_text
from ..robot import Robot
from . import balance as _balance
from . import scene
from .viewer import DEFAULT_FPS, Viewer


def sample(n: int, dt: float, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Which of n configurations (one per dt s, the first at t = 0) to show at ``fps``.

    Returns (frame numbers, indices): frame k is shown at k / fps s with the configuration
    nearest that time; a last frame shows the last configuration at its own time (a
    fractional frame number when the run's length is not a whole number of periods).
    """
    if n < 1:
        raise ValueError("no configurations to replay")
    if dt <= 0 or fps <= 0:
        raise ValueError("dt and fps must be positive")
    duration = (n - 1) * dt
    whole = int(np.floor(duration * fps + 1e-9))
    frames = np.arange(whole + 1, dtype=float)
    idx = np.minimum(np.rint(frames / fps / dt).astype(int), n - 1)
    if frames[-1] < duration * fps - 1e-9:  # the clip lasts exactly as long as the run
        frames = np.append(frames, duration * fps)
        idx = np.append(idx, n - 1)
    return frames, idx


def build_animation(viewer: Viewer, qs: Sequence[np.ndarray], dt: float,
                    fps: float = DEFAULT_FPS, targets: Mapping | None = None,
                    obstacles: Mapping | None = None, near: Mapping | None = None,
                    near_geometries: Mapping | None = None,
                    balance: _balance.BalanceView | None = None) -> Animation:
    """A Meshcat Animation moving every drawn geometry of ``viewer`` through qs, and the
    targets given as per-configuration series (moving targets) along; likewise obstacles
    (name -> (shape, pose series)). ``near`` (obstacle names) and ``near_geometries`` (robot
    collision geometries given a warning copy by ``Viewer.add_collision_warnings``) map to one
    bool per configuration: the warning copy is shown (scale 1, the normal copy scale 0) at
    those frames, switched within a hundredth of a frame so it does not fade in or out.
    ``balance`` (a ``balance_view`` of the run, drawn with ``Viewer.show_balance``) moves the
    CoM, its projection and the contacts' markers, and shows each support polygon, the
    projection's warning colour and each contact's marker (scale 1, else 0) at the frames
    where they apply, switched the same way.

    Each geometry gets position, quaternion and (for scaled or mirrored meshes) scale tracks,
    split as three.js splits a matrix (``scene.decompose``), so mirrored meshes stay right.
    """
    robot = viewer.robot
    model, data = robot.model, robot.model.createData()
    groups = [(robot.visual_model, pin.GeometryType.VISUAL)]
    if viewer.show_collision:
        groups.append((robot.collision_model, pin.GeometryType.COLLISION))
    groups = [(g, kind, pin.GeometryData(g)) for g, kind in groups if g is not None]
    anim = Animation(default_framerate=fps)
    frames, idx = sample(len(qs), dt, fps)
    moving = {}
    for name, value in (targets or {}).items():
        series = scene.target_series(value, len(qs))
        if series is not None:
            moving[f"{scene.TARGETS}/{scene.node_name(name)}"] = series
    for name, (_shape, pose) in (obstacles or {}).items():
        series = scene.target_series(pose, len(qs))
        if series is not None:
            moving[f"{scene.OBSTACLES}/{scene.node_name(name)}"] = series
    if balance is not None and balance.n == len(qs):
        moving.update(_balance.animation_series(balance))
    else:
        balance = None
    previous: dict[str, np.ndarray] = {}

    def key(at, name, T):
        position, quat, split_scale = scene.decompose(T)
        quat = np.array(quat)
        if name in previous and np.dot(previous[name], quat) < 0:
            quat = -quat  # the same rotation, the short way from the last key
        previous[name] = quat
        node = at[name]
        node.set_property("position", "vector3", position)
        node.set_property("quaternion", "quaternion", [float(c) for c in quat])
        return split_scale

    for frame, i in zip(frames, idx):
        pin.forwardKinematics(model, data, np.asarray(qs[i], dtype=float))
        at = anim.at_frame(viewer.vis, float(frame))
        for name, series in moving.items():
            key(at, name, scene.as_matrix(series[i]))
        for geom_model, kind, geom_data in groups:
            pin.updateGeometryPlacements(model, data, geom_model, geom_data)
            for k, obj in enumerate(geom_model.geometryObjects):
                name = viewer.pin_viz.getViewerNodeName(obj, kind)
                scale = np.asarray(obj.meshScale, dtype=float)
                T = geom_data.oMg[k].homogeneous @ np.diag([*scale, 1.0])
                split_scale = key(at, name, T)
                if (frame == frames[0] or frame == frames[-1]) and \
                        not np.allclose(split_scale, 1.0):
                    at[name].set_property("scale", "vector3", split_scale)
    for name, values in (near or {}).items():
        node = f"{scene.OBSTACLES}/{scene.node_name(name)}"
        _switch_keys(anim, viewer, frames, idx, values, {
            f"{node}/{scene.NORMAL_CHILD}": (scene.SHOWN, scene.HIDDEN),
            f"{node}/{scene.WARNING_CHILD}": (scene.HIDDEN, scene.SHOWN)})
    for name, values in (near_geometries or {}).items():
        if name in viewer._collision_warnings:
            node = f"{viewer.collision_node(name)}/{scene.WARNING_CHILD}"
            _switch_keys(anim, viewer, frames, idx, values,
                         {node: (scene.HIDDEN, scene.SHOWN)})
    for values, nodes in (_balance.animation_switches(balance) if balance is not None else []):
        _switch_keys(anim, viewer, frames, idx, values, nodes)
    return anim


def _switch_keys(anim: Animation, viewer: Viewer, frames, idx, values, nodes: dict) -> None:
    """Scale keys of ``nodes`` (path -> (scale when off, scale when on)) following the flags
    ``values`` (one per configuration): a key at the first and last frame and a pair of keys
    at each change, so the scale holds between changes and jumps at them."""
    if len(values) <= int(max(idx)):
        return
    flags = [bool(values[i]) for i in idx]

    def put(frame, on):
        at = anim.at_frame(viewer.vis, float(frame))
        for path, scales in nodes.items():
            at[path].set_property("scale", "vector3", list(scales[on]))

    put(frames[0], flags[0])
    last = 0  # the frame of the last key
    for k in range(1, len(flags)):
        if flags[k] != flags[k - 1]:
            put(frames[k] - min(0.01, (frames[k] - frames[k - 1]) / 2), flags[k - 1])
            put(frames[k], flags[k])
            last = k
    if last < len(flags) - 1:
        put(frames[-1], flags[-1])


def record_html(robot: Robot, qs: Sequence[np.ndarray], dt: float, path: str | Path,
                targets: Mapping[str, object] | None = None, show_collision: bool = False,
                fps: float = DEFAULT_FPS, obstacles: Mapping[str, tuple] | None = None,
                play: bool = True, camera: tuple | None = None,
                near: Mapping[str, Sequence[bool]] | None = None,
                near_geometries: Mapping[str, Sequence[bool]] | None = None,
                balance: _balance.BalanceView | None = None) -> Path:
    """Write one self-contained HTML file that replays qs (one per dt s) offline.

    The page has Meshcat's animation controls (Open Controls > Animations: play, pause,
    reset, time, timeScale) and starts playing once loaded unless ``play`` is False. The run
    is subsampled to ``fps`` frames per second of run time. ``targets`` maps names to
    poses (drawn as triads) or points (spheres), e.g. ``targets_of(setup.tasks)``, or to a
    series of them, one per configuration (a moving target, e.g. from ``TargetLog``);
    ``obstacles`` maps names to (shape, pose) or (shape, [pose per configuration]) (a moving
    obstacle); ``near`` maps obstacle names, and ``near_geometries`` robot collision geometry
    names (drawn with ``show_collision``), to one bool per configuration: drawn in the
    warning colour where True (e.g. ``collision_view(setup.scene, record.collision)`` gives
    all three); ``balance`` (``balance_view(record.balance, setup.contacts)``) draws the
    support polygon, the CoM and its projection, and the contacts that hold, at each frame as
    the run had them; ``camera`` is (target, eye) in world
    coordinates, by default framing the robot over the run. Meshes, viewer script and all are
    inlined
    (several MB); the file opens from disk with no server and no network.
    """
    path = Path(path)
    qs = [np.asarray(q, dtype=float) for q in qs]
    if not qs:
        raise ValueError("no configurations to record")
    targets = dict(targets or {})
    with Viewer(robot, show_collision=show_collision, camera=None) as viewer:
        for name, target in targets.items():
            viewer.show_target(name, target)
        for name, (shape, pose) in (obstacles or {}).items():
            viewer.show_obstacle(name, shape, pose)
        near_geometries = {name: v for name, v in (near_geometries or {}).items() if any(v)}
        viewer.add_collision_warnings(near_geometries)
        if balance is not None and balance.n != len(qs):
            balance = None  # not this run's
        viewer.show_balance(balance)
        viewer.display(qs[0])
        if camera is None:
            points = [scene.as_matrix(scene.first_target(t))[:3, 3] for t in targets.values()]
            for _shape, pose in (obstacles or {}).values():
                series = scene.target_series(pose, len(qs)) or [pose]
                points += [scene.as_matrix(series[0])[:3, 3], scene.as_matrix(series[-1])[:3, 3]]
            if balance is not None:
                points += _balance.extent(balance)
            viewer.frame([qs[0], qs[len(qs) // 2], qs[-1]], extra_points=points)
        else:
            viewer.set_camera(*camera)
        viewer.vis.set_animation(build_animation(viewer, qs, dt, fps, targets, obstacles, near,
                                                 near_geometries, balance),
                                 play=play, repetitions=1)
        html = viewer.static_html()
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, html)  # whole or not at all
    return path
