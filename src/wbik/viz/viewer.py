"""The live viewer: a loopback Meshcat server, Pinocchio's MeshcatVisualizer, targets, obstacles."""

from __future__ import annotations

import contextlib
import io
import logging
import time
import webbrowser
from collections.abc import Sequence
from pathlib import Path

import warnings

import numpy as np
import zmq

with warnings.catch_warnings():  # meshcat's server module imports zmq.eventloop.ioloop
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
    import meshcat.servers.zmqserver  # noqa: F401
from pinocchio.visualize import MeshcatVisualizer

from ..robot import Robot
from . import balance as _balance
from . import meshes, scene
from .process import ServerProcess, ViewerError

log = logging.getLogger(__name__)

DEFAULT_FPS = 30.0
REQUEST_TIMEOUT_MS = 20_000  # a reply slower than this means the server is gone
_PRIMITIVES = ("BOX", "CYLINDER", "SPHERE", "CAPSULE", "CONE")


def _pin_material(obj, color=None):
    """The material Pinocchio's viewer gives a mesh it sends with a material of its own: the
    URDF colour (or ``color``), translucent below alpha 1 (the Phong parameters it sets as
    attributes never reach the page, so none are set here either)."""
    import meshcat.geometry as mg

    rgba = list(obj.meshColor if color is None else color)
    alpha = float(rgba[3])
    return mg.MeshPhongMaterial(color=scene.color_int(rgba[:3]), opacity=alpha,
                                transparent=alpha != 1.0)


class _Visualizer(MeshcatVisualizer):
    """Pinocchio's MeshcatVisualizer, except that .dae and .obj mesh files are read on wbik's
    side (``wbik.viz.meshes``) and sent as ready buffers: Meshcat's page merges their
    sub-meshes itself, which drops some objects and hides others. A visual COLLADA mesh keeps
    its own materials (as Meshcat's page would show it); an OBJ mesh, and any mesh drawn in
    one colour (collision geometry), gets Pinocchio's material. ``collision_material``, when
    set, is used instead for collision geometry read from files (STL included)."""

    collision_material = None

    def file_geometry(self, obj):
        """A mesh file's geometry for one material: read by wbik (.dae, .obj) when it
        matches Coal's copy, else Meshcat's own loader (STL), else None."""
        import meshcat.geometry as mg

        if meshes.convertible(obj.meshPath):
            data = meshes.read_mesh(obj.meshPath, looks=False)
            if data is not None and meshes.matches_coal(data, obj):
                return meshes.plain_geometry(data)
        geom = self.loadMeshFromFile(obj)
        return geom if isinstance(geom, mg.Geometry) and not hasattr(geom, "path") else None

    def loadViewerGeometryObject(self, geometry_object, geometry_type, color=None):
        import pinocchio as pin

        obj = geometry_object
        path = obj.meshPath or ""
        if path and path.upper() not in _PRIMITIVES:
            node = self.viewer[self.getViewerNodeName(obj, geometry_type)]
            if geometry_type == pin.GeometryType.COLLISION and self.collision_material is not None:
                geom = self.file_geometry(obj)
                if geom is not None:
                    node.set_object(geom, self.collision_material)
                    return
            elif meshes.convertible(path):
                looks = geometry_type == pin.GeometryType.VISUAL and \
                    Path(path).suffix.lower() == ".dae"
                data = meshes.read_mesh(path, looks=looks)
                if data is not None and meshes.matches_coal(data, obj):
                    if looks:
                        node.set_object(meshes.looks_mesh(data))
                    else:
                        node.set_object(meshes.plain_geometry(data), _pin_material(obj, color))
                    return
                log.debug("%s: %s %s; Meshcat's page reads it", obj.name, path,
                          "unreadable" if data is None else "does not match Coal's copy")
        super().loadViewerGeometryObject(geometry_object, geometry_type, color)


class Viewer:
    """A Meshcat viewer of ``robot`` served on 127.0.0.1 only.

    >>> with Viewer(robot) as viewer:
    ...     print(viewer.url)
    ...     viewer.display(q)

    ``show_collision`` draws the collision geometry too (translucent orange over the visuals).
    ``close()`` (or leaving the ``with`` block, or the interpreter exiting) stops the server
    process and waits for it.
    """

    def __init__(self, robot: Robot, open: bool = False, show_collision: bool = False,
                 host: str = "127.0.0.1", camera: str | None = "auto"):
        self.robot = robot
        self.show_collision = bool(show_collision and robot.collision_model is not None)
        self._closed = False
        self._collision_warnings: set[str] = set()
        self._balance: _balance.BalanceState | None = None
        self._server = ServerProcess(host)
        try:
            with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL itself
                self.vis = meshcat.Visualizer(zmq_url=self._server.zmq_url)
            self._guard_socket()
            # collision geometry is sent only when shown (the page would load it for nothing)
            self.pin_viz = _Visualizer(robot.model,
                                       robot.collision_model if self.show_collision else None,
                                       robot.visual_model)
            if self.show_collision:
                self.pin_viz.collision_material = self._collision_material()
            self.pin_viz.initViewer(viewer=self.vis)
            self.pin_viz.loadViewerModel(rootNodeName=scene.ROOT,
                                         collision_color=list(scene.COLLISION_RGBA))
            self.pin_viz.displayCollisions(self.show_collision)
            self.q = robot.q0
            self.set_background()
            if camera == "auto":
                self.frame(self.q)
            self.display(self.q)
            if open:
                webbrowser.open(self.url, new=2)
        except BaseException:
            self.close()
            raise

    @staticmethod
    def _collision_material():
        """Collision meshes read from files get an unlit material (the STL files of the
        bundled robots carry zero or invalid normals, which leave a lit material black),
        drawn through the visual meshes they often coincide with or sit just inside of.
        Primitives keep Pinocchio's lit material (their shapes have proper normals)."""
        import meshcat.geometry as mg

        r, g, b, a = scene.COLLISION_RGBA
        return mg.MeshBasicMaterial(color=scene.color_int((r, g, b)), opacity=a,
                                    transparent=True, depthTest=False, depthWrite=False)

    def _guard_socket(self) -> None:
        sock = self.vis.window.zmq_socket
        sock.setsockopt(zmq.RCVTIMEO, REQUEST_TIMEOUT_MS)
        sock.setsockopt(zmq.SNDTIMEO, REQUEST_TIMEOUT_MS)
        sock.setsockopt(zmq.LINGER, 0)

    # ---- state ------------------------------------------------------------------------------
    @property
    def url(self) -> str:
        """The page to open in a browser (http://127.0.0.1:PORT/static/)."""
        return self._server.web_url

    @property
    def server_pid(self) -> int:
        return self._server.pid

    @property
    def closed(self) -> bool:
        return self._closed

    def _check(self) -> None:
        if self._closed:
            raise ViewerError("the viewer is closed")
        if not self._server.running():
            raise ViewerError("the Meshcat server process has exited")

    def _request(self, fn, *args):
        self._check()
        try:
            return fn(*args)
        except zmq.Again:
            raise ViewerError("the Meshcat server stopped answering") from None

    def clients(self) -> int:
        """How many browser pages are connected right now."""
        def ask():
            sock = self.vis.window.zmq_socket
            sock.send(b"clients")
            return int(sock.recv())
        return self._request(ask)

    def wait_for_browser(self, timeout: float | None = None, poll: float = 0.1) -> bool:
        """Block until a browser page is connected (True) or ``timeout`` s have passed."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.clients() == 0:
            if deadline is not None and time.monotonic() >= deadline:
                return False
            time.sleep(poll)
        return True

    # ---- drawing ----------------------------------------------------------------------------
    def display(self, q: np.ndarray) -> None:
        """Place the robot at configuration q (one message per geometry object)."""
        q = np.asarray(q, dtype=float)
        self._request(self.pin_viz.display, q)
        self.q = q

    def show_target(self, name: str, target, size: float = 0.1,
                    color=scene.TARGET_COLOR) -> None:
        """Draw a task target: a pose (SE3, 4x4, (position, quat_wxyz)) as a frame triad of
        ``size`` m, a 3-vector as a sphere (a series of them: the first). Calling again with
        the same name redraws it."""
        self._request(scene.draw_target, self.vis[scene.TARGETS][scene.node_name(name)],
                      scene.first_target(target), size, color)

    def show_obstacle(self, name: str, shape, pose=None) -> None:
        """Draw an obstacle: ``shape`` a wbik.viz.Shape or a dict (see ``as_shape``), ``pose``
        an SE3, 4x4, (position, quat_wxyz), 3-vector or None (world origin); a series of
        poses: the first. It gets a hidden warning-coloured copy (``set_near``)."""
        shape = scene.as_shape(shape)
        node = self.vis[scene.OBSTACLES][scene.node_name(name)]

        def draw():
            scene.draw_obstacle(node, shape)
            node.set_transform(scene.as_matrix(scene.first_target(pose) if pose is not None
                                               else None))
        self._request(draw)

    def set_near(self, name: str, near: bool = True) -> None:
        """Draw the obstacle ``name`` in the warning colour (True) or its own (False)."""
        self._request(scene.set_warning, self.vis[scene.OBSTACLES][scene.node_name(name)],
                      bool(near))

    def collision_node(self, geometry: str) -> str:
        """The Meshcat path (under the viewer) of the robot collision geometry named so."""
        import pinocchio as pin

        model = self.robot.collision_model
        if model is None or not model.existGeometryName(geometry):
            raise ViewerError(f"no collision geometry named {geometry!r}")
        obj = model.geometryObjects[model.getGeometryId(geometry)]
        return self.pin_viz.getViewerNodeName(obj, pin.GeometryType.COLLISION)

    def add_collision_warnings(self, geometries) -> list[str]:
        """Give the named robot collision geometries a hidden warning-coloured copy (drawn
        over them, see ``set_collision_near``); only with ``show_collision``. Returns the
        names that got one."""
        import coal
        import meshcat.geometry as mg

        if not self.show_collision:
            return []
        r, g, b, a = scene.WARNING_RGBA
        mat = mg.MeshBasicMaterial(color=scene.color_int((r, g, b)), opacity=a,
                                   transparent=True, depthTest=False, depthWrite=False)
        model = self.robot.collision_model
        done = []
        for name in geometries:
            if not model.existGeometryName(name):
                continue
            obj = model.geometryObjects[model.getGeometryId(name)]
            if isinstance(obj.geometry, coal.ShapeBase):
                geom = self.pin_viz.loadPrimitive(obj)
            else:
                geom = self.pin_viz.file_geometry(obj)
            if not isinstance(geom, mg.Geometry):
                continue
            node = self.vis[self.collision_node(name)][scene.WARNING_CHILD]
            self._request(lambda node=node, geom=geom: (
                node.set_object(geom, mat), node.set_property("scale", scene.HIDDEN)))
            done.append(name)
        self._collision_warnings.update(done)
        return done

    def set_collision_near(self, geometry: str, near: bool = True) -> None:
        """Show (True) or hide the warning copy of a robot collision geometry (one made by
        ``add_collision_warnings``)."""
        if geometry not in self._collision_warnings:
            return
        node = self.vis[self.collision_node(geometry)][scene.WARNING_CHILD]
        self._request(node.set_property, "scale", scene.SHOWN if near else scene.HIDDEN)

    def show_balance(self, view: _balance.BalanceView | None) -> None:
        """Draw a run's support polygons, CoM (and its projection) and contacts, as at its
        first configuration (``view`` from ``balance_view``; None: remove them)."""
        node = self.vis[scene.BALANCE]
        if view is None:
            self._request(node.delete)
            self._balance = None
            return
        self._request(_balance.draw_balance, node, view)
        self._balance = _balance.BalanceState(view)

    def balance_at(self, i: int) -> None:
        """Show the balance drawn by ``show_balance`` as at configuration i: the CoM and its
        projection move; the polygon shown, the projection's colour and the contacts'
        markers are sent only when they change."""
        if self._balance is not None:
            self._request(self._balance.at, self.vis[scene.BALANCE], int(i))

    def remove(self, name: str) -> None:
        """Remove a target or obstacle drawn under ``name``."""
        node = scene.node_name(name)
        self._request(lambda: (self.vis[scene.TARGETS][node].delete(),
                               self.vis[scene.OBSTACLES][node].delete()))

    def set_camera(self, target: Sequence[float], eye: Sequence[float]) -> None:
        """Look from ``eye`` at ``target`` (world coordinates, metres)."""
        self._request(scene.set_camera, self.vis, target, eye)

    def frame(self, q=None, direction=scene.VIEW_DIRECTION, extra_points=(),
              margin: float = 1.1) -> None:
        """Aim the camera so the robot at q (default: as displayed; or a list of
        configurations, all of them) and ``extra_points`` fill the view; ``margin`` scales
        the distance at which they would just fit."""
        q = self.q if q is None else q
        geom = self.robot.visual_model if self.robot.visual_model is not None \
            else self.robot.collision_model
        points = scene.geometry_points(self.robot.model, geom, q, extra_points)
        self.set_camera(*scene.camera_for(points, direction, margin=margin))

    def show_grid(self, visible: bool = True) -> None:
        """Show or hide Meshcat's floor grid (headless SwiftShader draws only the far half of
        its lines, so screenshots look better without it)."""
        self._request(self.vis["/Grid"].set_property, "visible", bool(visible))

    def set_background(self, top=(0.98, 0.98, 0.99), bottom=(0.70, 0.73, 0.78)) -> None:
        """The page's background gradient, RGB colours in 0..1 (Meshcat scales them by 255
        when they come as a command)."""
        self._request(lambda: (self.vis["/Background"].set_property(
                                   "top_color", [float(c) for c in top]),
                               self.vis["/Background"].set_property(
                                   "bottom_color", [float(c) for c in bottom])))

    def static_html(self) -> str:
        """The current scene as one self-contained HTML page."""
        return self._request(self.vis.static_html)

    # ---- playback ---------------------------------------------------------------------------
    def animate(self, qs: Sequence[np.ndarray], dt: float, speed: float = 1.0,
                fps: float = DEFAULT_FPS, targets: dict | None = None,
                obstacles: dict | None = None, near: dict | None = None,
                near_geometries: dict | None = None,
                balance: _balance.BalanceView | None = None) -> int:
        """Play the configurations qs (one per ``dt`` s) at ``speed`` times real time.

        At most ``fps`` displays per second: at each display the configuration due at that
        wall-clock time is shown (ticks in between are skipped, a slow display drops frames
        rather than slowing the replay); the last configuration is always shown. ``targets``
        maps names of targets drawn with ``show_target`` to per-configuration series (moving
        targets), moved along; ``obstacles`` maps names of obstacles drawn with
        ``show_obstacle`` to (shape, pose series) (moving obstacles, moved along), ``near``
        obstacle names and ``near_geometries`` robot collision geometry names to one bool per
        configuration: warning colour at those shown. ``balance`` (from ``balance_view``,
        one entry per configuration) is drawn with ``show_balance`` unless it already is, and
        follows the replay. Returns the number of displays.
        """
        if not len(qs):
            return 0
        if dt <= 0 or speed <= 0 or fps <= 0:
            raise ValueError("dt, speed and fps must be positive")
        last = len(qs) - 1
        moving = {}
        for name, value in (targets or {}).items():
            series = scene.target_series(value, len(qs))
            if series is not None:
                moving[scene.node_name(name)] = series
        moving_obstacles = {}
        for name, (_shape, pose) in (obstacles or {}).items():
            series = scene.target_series(pose, len(qs))
            if series is not None:
                moving_obstacles[scene.node_name(name)] = series
        flags = {name: list(v) for name, v in (near or {}).items() if len(v) == len(qs)}
        geometry_flags = {name: list(v) for name, v in (near_geometries or {}).items()
                          if len(v) == len(qs)}
        if balance is not None and balance.n != len(qs):
            balance = None  # not this run's
        if balance is not None and (self._balance is None or self._balance.view is not balance):
            self.show_balance(balance)
        shown_near: dict = {}
        period = 1.0 / fps
        start = time.perf_counter()
        shown = 0
        while True:
            now = time.perf_counter()
            i = min(last, int((now - start) * speed / dt + 1e-9))
            self.display(qs[i])
            for name, series in moving.items():
                self._request(self.vis[scene.TARGETS][name].set_transform,
                              scene.as_matrix(series[i]))
            for name, series in moving_obstacles.items():
                self._request(self.vis[scene.OBSTACLES][name].set_transform,
                              scene.as_matrix(series[i]))
            for kind, table, setter in (("o", flags, self.set_near),
                                        ("g", geometry_flags, self.set_collision_near)):
                for name, values in table.items():
                    if shown_near.get((kind, name)) != bool(values[i]):  # only on a change
                        setter(name, bool(values[i]))
                        shown_near[(kind, name)] = bool(values[i])
            if balance is not None:
                self.balance_at(i)
            shown += 1
            if i == last:
                return shown
            next_at = start + shown * period
            delay = next_at - time.perf_counter()
            if delay > 0:
                time.sleep(delay)

    # ---- lifetime ---------------------------------------------------------------------------
    def close(self) -> None:
        """Stop the server process and wait for it; safe to call more than once."""
        if self._closed:
            return
        self._closed = True
        vis = getattr(self, "vis", None)
        if vis is not None:
            with contextlib.suppress(Exception):
                vis.window.zmq_socket.close(linger=0)
        self._server.stop()

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        with contextlib.suppress(Exception):
            self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else self.url
        return f"<wbik.viz.Viewer {self.robot.name} {state}>"
