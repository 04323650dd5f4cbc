"""Start and stop the loopback Meshcat server process (``_server.py``)."""

from __future__ import annotations

import atexit
import os
import selectors
import subprocess
import sys
import time
import weakref
from pathlib import Path

from ..errors import WbikError

SERVER_SCRIPT = Path(__file__).with_name("_server.py")
_live: weakref.WeakSet = weakref.WeakSet()


class ViewerError(WbikError):
    """The Meshcat server could not be started or stopped answering."""


class ServerProcess:
    """One Meshcat server process bound to ``host``; ``stop()`` kills it and waits for it.

    Every server still running when the interpreter exits is stopped by an ``atexit`` hook;
    a parent killed outright (SIGKILL) is noticed by the server itself within half a second.
    """

    def __init__(self, host: str = "127.0.0.1", timeout: float = 20.0):
        self.host = host
        env = dict(os.environ)
        env.pop("PYTHONSTARTUP", None)
        cmd = [sys.executable, "-u", str(SERVER_SCRIPT), "--host", host,
               "--parent", str(os.getpid())]
        # A session of its own: a Ctrl-C in the terminal reaches only us, and we stop the
        # server in our own clean-up (a server gone first would leave our requests hanging).
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, env=env, start_new_session=True)
        _live.add(self)
        try:
            lines = self._read_urls(timeout)
        except BaseException:
            self.stop()
            raise
        self.zmq_url = lines["zmq_url"]
        self.web_url = lines["web_url"]

    @property
    def pid(self) -> int:
        return self.proc.pid

    def _read_urls(self, timeout: float) -> dict[str, str]:
        found: dict[str, str] = {}
        deadline = time.monotonic() + timeout
        buf = b""
        with selectors.DefaultSelector() as sel:
            sel.register(self.proc.stdout, selectors.EVENT_READ)
            while len(found) < 2:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise ViewerError(f"the Meshcat server did not start within {timeout:g} s")
                if not sel.select(left):
                    continue
                chunk = os.read(self.proc.stdout.fileno(), 4096)
                if not chunk:  # the server exited
                    err = self.proc.stderr.read().decode(errors="replace").strip()
                    self.proc.wait()
                    raise ViewerError("the Meshcat server exited at start (code "
                                      f"{self.proc.returncode}): {err[-2000:]}")
                buf += chunk
                *complete, buf = buf.split(b"\n")
                for line in complete:
                    key, sep, value = line.decode(errors="replace").strip().partition("=")
                    if sep and key in ("zmq_url", "web_url"):
                        found[key] = value
        return found

    def running(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout: float = 3.0) -> None:
        """Terminate the server (SIGTERM, then SIGKILL after ``timeout``) and reap it."""
        proc = self.proc
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        for stream in (proc.stdout, proc.stderr):
            if stream is not None and not stream.closed:
                stream.close()
        _live.discard(self)


@atexit.register
def _stop_all() -> None:
    for server in list(_live):
        server.stop()
