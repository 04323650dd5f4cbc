"""A Meshcat server bound to one address (127.0.0.1 by default), run as its own process.

meshcat-python's own server (``meshcat.servers.zmqserver``) takes no host argument in the
installed version: its web server listens on every interface. This script reuses its bridge
but binds both the ZeroMQ socket and the web server to ``--host`` only, refuses websocket
connections whose Host or Origin is not that address (or ``localhost``), answers a
``clients`` request with the number of connected browsers, and exits by itself when the
process that started it is gone (so a killed parent leaves no server behind).

It is started as a script (``python -u _server.py``), not as ``-m wbik.viz._server``: it
imports only meshcat and tornado, not wbik and Pinocchio, so it is up in a fraction of a
second. It prints ``zmq_url=...`` and ``web_url=...`` on stdout, then nothing more there.
"""

from __future__ import annotations

import argparse
import base64
import os
import signal
import sys
from urllib.parse import urlsplit

import tornado.ioloop
import tornado.web
from meshcat.servers import zmqserver as mz

LOOPBACK_NAMES = {"127.0.0.1", "localhost", "::1", "[::1]"}


class _BoundApplication(tornado.web.Application):
    """A tornado application whose listen() binds only the bridge's address."""

    def __init__(self, address: str, handlers):
        super().__init__(handlers)
        self._address = address

    def listen(self, port, address=None, **kwargs):
        return super().listen(port, address=self._address, **kwargs)


class _CheckedWebSocket(mz.WebSocketHandler):
    """Meshcat's websocket, accepted only from a page served by this very address."""

    def check_origin(self, origin):
        allowed = LOOPBACK_NAMES | {self.bridge.host}
        host = urlsplit("//" + self.request.host).hostname or ""
        origin_host = urlsplit(origin).hostname or ""
        return host in allowed and origin_host in allowed


def scene_commands(tree) -> list[bytes]:
    """The scene as Meshcat commands, in the order a page must apply them: every node's
    object, properties and transform (tree order), then the animations.

    meshcat's own order puts an animation where its node is (the root's comes first), so a
    page could start a replay before the robot's placements arrive, and those placements,
    arriving after the replay has ended, then left it on the first configuration."""
    scene, animations = [], []
    for node in mz.walk(tree):
        if node.object is not None:
            scene.append(node.object)
        scene.extend(node.properties)
        if node.transform is not None:
            scene.append(node.transform)
        if node.animation is not None:
            animations.append(node.animation)
    return scene + animations


# A page replays the commands in their order: meshcat's own static page starts one fetch()
# per command and applies each when it resolves, in whatever order they resolve.
_ORDERED_SCRIPT = """
var wbik_commands = [
{fetches}
];
(async () => {{
    for (const pending of wbik_commands) {{
        try {{  // one bad command must not stop the others
            const buffer = await (await pending).arrayBuffer();
            viewer.handle_command_bytearray(new Uint8Array(buffer));
        }} catch (error) {{
            console.error(error);
        }}
    }}
}})();
"""


def static_html(tree) -> str:
    """One self-contained page (viewer script and scene inlined) that applies the scene's
    commands in order (``scene_commands``)."""
    fetches = ",\n".join(
        'fetch("data:application/octet-binary;base64,{}")'.format(
            base64.b64encode(data).decode("ascii")) for data in scene_commands(tree))
    with open(os.path.join(mz.VIEWER_ROOT, "main.min.js")) as f:
        viewer_js = f.read()
    return _PAGE.format(viewer_js=viewer_js, commands=_ORDERED_SCRIPT.format(fetches=fetches))


_PAGE = """<!DOCTYPE html>
<html>
    <head> <meta charset=utf-8> <title>MeshCat</title> </head>
    <body>
        <div id="meshcat-pane">
        </div>
        <script>
{viewer_js}
        </script>
        <script>
            var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
{commands}
        </script>
        <style>
            body {{margin: 0; }}
            #meshcat-pane {{
                width: 100vw;
                height: 100vh;
                overflow: hidden;
            }}
        </style>
        <script id="embedded-json"></script>
    </body>
</html>
"""


class BoundBridge(mz.ZMQWebSocketBridge):
    """meshcat's ZMQ <-> websocket bridge with every socket bound to ``host``; a page gets
    the scene with the animations last (``scene_commands``), on connecting and in
    ``static_html``."""

    def make_app(self):
        return _BoundApplication(self.host, [
            (r"/static/(.*)", mz.StaticFileHandlerNoCache,
             {"path": mz.VIEWER_ROOT, "default_filename": mz.VIEWER_HTML}),
            (r"/", _CheckedWebSocket, {"bridge": self}),
        ])

    def handle_zmq(self, frames):
        if frames and frames[0] == b"clients":
            self.zmq_socket.send(str(len(self.websocket_pool)).encode())
            return
        if frames and frames[0] == b"get_scene":
            self.zmq_socket.send(static_html(self.tree).encode("utf-8"))
            return
        super().handle_zmq(frames)

    def send_scene(self, websocket):
        for data in scene_commands(self.tree):
            websocket.write_message(data, binary=True)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--parent", type=int, default=None,
                        help="exit when this process is no longer our parent")
    args = parser.parse_args(argv)

    bridge = BoundBridge(host=args.host)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    # Nobody reads our output any more: a full pipe would block the server.
    log = os.environ.get("WBIK_VIZ_SERVER_LOG")
    fd = os.open(log or os.devnull, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
    os.dup2(fd, 1)
    os.dup2(fd, 2)

    loop = tornado.ioloop.IOLoop.current()

    def stop(*_):
        loop.add_callback(loop.stop)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    if args.parent is not None:
        def watch_parent():
            if os.getppid() != args.parent:
                loop.stop()

        tornado.ioloop.PeriodicCallback(watch_parent, 500).start()
    try:
        bridge.run()
    finally:
        sys.stdout.flush()


if __name__ == "__main__":
    main()
