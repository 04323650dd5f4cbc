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


class BoundBridge(mz.ZMQWebSocketBridge):
    """meshcat's ZMQ <-> websocket bridge with every socket bound to ``host``."""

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
        super().handle_zmq(frames)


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
