"""Where the chunks run: this process, a process pool, or Ray actors.

Each engine is built from the pickled ``Problem`` (sent once to each worker, which builds
its ``ChunkSolver`` from it: the model is loaded once per worker), reports its start-up
time apart (``startup``: the workers started and ready), and ``run(todo)`` yields
``(chunk index, ChunkResult)`` as chunks finish, in any order. ``close()`` stops the
workers, also after Ctrl-C.

- ``Serial``: this process, in order.
- ``Pool``: ``workers`` processes (forked where the platform can, as ``wbik srdf``'s pool:
  they start in milliseconds and scripts need no ``if __name__ == "__main__"`` guard; else
  spawned); they ignore SIGINT, which this process handles: Ctrl-C cancels what has not
  started and lets the chunks in hand finish (about 0.1 s each), which are kept.
- ``RayEngine``: one actor per CPU, on a local Ray started here (``address=None``: listening
  on 127.0.0.1 only, shut down at the end) or on an existing cluster (``address``:
  ``"auto"``, ``"ray://host:10001"``, ``"host:6379"``); the Problem is put in Ray's object
  store once, and each actor builds its solver from it.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import queue
import shutil
import signal
import tempfile
import time
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from ..errors import WbikError
from .batch import ChunkResult, ChunkSolver

IN_FLIGHT = 2  # chunks handed to each worker at once: one running, one waiting


def cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _openblas() -> list:
    """(set, get) of the number of threads of every OpenBLAS loaded in this process (numpy's
    and scipy's each bundle one), found by name in /proc/self/maps; [] elsewhere."""
    import ctypes

    try:
        with open("/proc/self/maps") as f:
            paths = sorted({line.split()[-1] for line in f
                            if "openblas" in line.rsplit("/", 1)[-1].lower()})
    except OSError:
        return []
    out = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)  # already loaded: the same library
        except OSError:
            continue
        for name in ("scipy_openblas_%s_num_threads64_", "scipy_openblas_%s_num_threads",
                     "openblas_%s_num_threads64_", "openblas_%s_num_threads"):
            set_, get_ = getattr(lib, name % "set", None), getattr(lib, name % "get", None)
            if set_ is not None and get_ is not None:
                set_.argtypes, get_.restype = [ctypes.c_int], ctypes.c_int
                out.append((set_, get_))
                break
    return out


def single_threaded_blas() -> list[tuple]:
    """OpenBLAS to one thread: IK's matrices are 6 x 7, so BLAS threads gain nothing, and on
    a machine busy with other work their spinning takes cores from the other workers. The
    same threading on every engine, too (Ray's workers start with one thread). Returns what
    ``restore_blas`` puts back."""
    saved = []
    for set_, get_ in _openblas():
        saved.append((set_, get_()))
        set_(1)
    return saved


def restore_blas(saved: list[tuple]) -> None:
    for set_, n in saved:
        set_(n)


class Serial:
    name = "serial"

    def __init__(self, problem: bytes):
        t0 = time.perf_counter()
        self.solver = ChunkSolver(problem)
        self.workers = 1
        self.startup = time.perf_counter() - t0
        self._blas = single_threaded_blas()  # while the batch runs

    def run(self, todo) -> Iterator[tuple[int, ChunkResult]]:
        for k, rows in todo:
            yield k, self.solver.solve(k, rows)

    def close(self) -> None:
        restore_blas(self._blas)
        self._blas = []


# ---- process pool -------------------------------------------------------------------------------
_WORKER: ChunkSolver | None = None


def _pool_init(problem: bytes, ready) -> None:
    global _WORKER
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    single_threaded_blas()
    _WORKER = ChunkSolver(problem)
    ready.put(os.getpid())


def _pool_solve(k: int, rows) -> ChunkResult:
    return _WORKER.solve(k, rows)


class Pool:
    name = "pool"

    def __init__(self, problem: bytes, workers: int, first: list):
        """``first``: the first chunks, handed out while the workers start (so that the
        start-up is measured as the time until every worker is ready)."""
        t0 = time.perf_counter()
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
        self.workers = workers
        self._ready = ctx.Queue()
        self.pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_pool_init,
                                        initargs=(problem, self._ready))
        self.pending = {}
        try:
            for k, rows in first:
                self.pending[self.pool.submit(_pool_solve, k, rows)] = k
            waiting = min(workers, max(1, len(first)))
            while waiting:
                try:
                    self._ready.get(timeout=0.1)
                    waiting -= 1
                except queue.Empty:
                    failed = [f for f in self.pending if f.done() and f.exception()]
                    if failed:  # a worker could not start (its error, here)
                        failed[0].result()
        except BaseException:
            self.close()
            raise
        self.startup = time.perf_counter() - t0

    def run(self, todo) -> Iterator[tuple[int, ChunkResult]]:
        todo = iter(todo)
        limit = IN_FLIGHT * self.workers
        for k, rows in todo:  # top up
            self.pending[self.pool.submit(_pool_solve, k, rows)] = k
            if len(self.pending) >= limit:
                break
        while self.pending:
            done, _ = wait(self.pending, return_when=FIRST_COMPLETED)
            for future in done:
                k = self.pending.pop(future)
                yield k, future.result()
                nxt = next(todo, None)
                if nxt is not None:
                    self.pending[self.pool.submit(_pool_solve, *nxt)] = nxt[0]

    def drain(self) -> Iterator[tuple[int, ChunkResult]]:
        """After Ctrl-C: cancel the chunks not started, yield those running as they end."""
        for future in list(self.pending):
            if future.cancel():
                del self.pending[future]
        for future in list(self.pending):
            with contextlib.suppress(Exception):
                result = future.result()
                yield self.pending[future], result
            self.pending.pop(future, None)

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)
        self._ready.close()
        self._ready.join_thread()


# ---- Ray ----------------------------------------------------------------------------------------
class RayChunkSolver:
    """The Ray actor (wrapped with ``ray.remote`` when Ray is used)."""

    def __init__(self, problem: bytes):
        single_threaded_blas()
        self.solver = ChunkSolver(problem)

    def ready(self) -> int:
        return os.getpid()

    def solve(self, k: int, rows) -> ChunkResult:
        return self.solver.solve(k, rows)


def import_ray():
    try:
        import ray
    except ImportError:
        raise WbikError("--engine ray needs Ray: pip install 'wbik[ray]' (or pip install "
                        "ray)") from None
    return ray


@contextlib.contextmanager
def _loopback_ray():
    """Ray on Linux advertises (and its agents bind) the machine's outward address even when
    asked for 127.0.0.1, unless it believes clusters are disabled (its switch for Windows and
    macOS): then the node's address is 127.0.0.1 and every Ray server listens there only."""
    name = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
    before = os.environ.get(name)
    os.environ[name] = "0"  # read at import, and by the processes Ray starts
    ray = import_ray()
    from ray._private import ray_constants  # the flag as read at import (if imported before)

    flag = getattr(ray_constants, "ENABLE_RAY_CLUSTER", None)
    if flag is not None:
        ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield ray
    finally:
        if flag is not None:
            ray_constants.ENABLE_RAY_CLUSTER = flag
        if before is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = before


def _reachable(address: str) -> None:
    """A clear error now when ``host:port`` (or ``ray://host:port``) refuses connections,
    rather than Ray's minutes of retries. ``auto`` and the like are left to Ray."""
    import socket

    rest = address.split("://", 1)[-1]
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit():
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=5).close()
    except OSError as exc:
        raise WbikError(f"cannot reach the Ray cluster at {address}: "
                        f"{exc.strerror or exc}") from None


class RayEngine:
    name = "ray"

    def __init__(self, problem: bytes, workers: int | None, address: str | None):
        import logging

        t0 = time.perf_counter()
        ray = import_ray()
        self.ray, self.actors, self.pending = ray, [], {}
        self.own = not ray.is_initialized()  # a Ray the caller started stays up
        self.local = self.own and address is None
        self.temp = None
        try:
            if self.local:
                n = workers or cores()
                # its sockets, logs and session files, removed at the end
                self.temp = tempfile.mkdtemp(prefix="wbik-ray-")
                with _loopback_ray() as ray:
                    ray.init(address="local", num_cpus=n, include_dashboard=False,
                             _node_ip_address="127.0.0.1", log_to_driver=False,
                             logging_level=logging.WARNING, object_store_memory=128 * 2**20,
                             _temp_dir=self.temp)
                node = ray.util.get_node_ip_address()
                if node != "127.0.0.1":
                    raise WbikError(f"the local Ray came up on {node}, not 127.0.0.1; not "
                                    "using it (its services would listen beyond loopback)")
            elif self.own:
                _reachable(address)
                try:
                    ray.init(address=address, log_to_driver=False,
                             logging_level=logging.WARNING)
                except (ConnectionError, RuntimeError, ValueError) as exc:
                    raise WbikError(f"cannot connect to the Ray cluster at {address}: "
                                    f"{str(exc).splitlines()[0] if str(exc) else exc!r}") from None
            self.started = time.perf_counter() - t0  # Ray itself
            cpus = int(ray.cluster_resources().get("CPU", 0))
            n = workers or cpus
            if n < 1:
                raise WbikError(f"the Ray cluster at {address or 'local'} has no CPU")
            ref = ray.put(problem)  # once; each actor reads it from the object store
            actor = ray.remote(num_cpus=1)(RayChunkSolver)
            self.actors = [actor.remote(ref) for _ in range(n)]
            ray.get([a.ready.remote() for a in self.actors])
        except BaseException:
            self.close()
            raise
        self.workers = n
        self.startup = time.perf_counter() - t0

    def run(self, todo) -> Iterator[tuple[int, ChunkResult]]:
        ray, todo = self.ray, iter(todo)
        for _ in range(IN_FLIGHT):
            for actor in self.actors:
                nxt = next(todo, None)
                if nxt is not None:
                    self.pending[actor.solve.remote(*nxt)] = (nxt[0], actor)
        while self.pending:
            done, _ = ray.wait(list(self.pending), num_returns=1)
            for ref in done:
                k, actor = self.pending.pop(ref)
                yield k, ray.get(ref)
                nxt = next(todo, None)
                if nxt is not None:
                    self.pending[actor.solve.remote(*nxt)] = (nxt[0], actor)

    def drain(self) -> Iterator[tuple[int, ChunkResult]]:
        """After Ctrl-C: the chunks already finished are kept; the others are dropped."""
        ray = self.ray
        refs = list(self.pending)
        if refs:
            with contextlib.suppress(Exception):
                done, _ = ray.wait(refs, num_returns=len(refs), timeout=0)
                for ref in done:
                    with contextlib.suppress(Exception):
                        yield self.pending[ref][0], ray.get(ref, timeout=1)
        self.pending.clear()

    def close(self) -> None:
        ray = self.ray
        for actor in self.actors:
            with contextlib.suppress(Exception):
                ray.kill(actor)
        self.actors = []
        if self.own:
            ray.shutdown()
        if self.temp is not None:
            shutil.rmtree(self.temp, ignore_errors=True)
