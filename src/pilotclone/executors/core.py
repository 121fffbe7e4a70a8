"""The executor abstraction (:class:`Executor`) and its local and Ray implementations.

See the package docstring (:mod:`pilotclone.executors`) and docs/executors.md.
"""

from __future__ import annotations

import contextlib
import functools
import json
import logging
import multiprocessing
import os
import pickle
import signal
import traceback
from collections.abc import Callable, Sequence
from multiprocessing import connection as mp_connection
from multiprocessing.connection import Connection
from types import TracebackType
from typing import Any, TypeVar

import numpy as np

from pilotclone.errors import PilotcloneError, UnknownNameError

#: The executors by name (``--executor``).
EXECUTORS: tuple[str, ...] = ("local", "ray")
#: Environment variable holding the Ray address (Ray's own name for it).
RAY_ADDRESS_ENV = "RAY_ADDRESS"
#: Environment variable holding a Ray runtime environment as JSON (docs/executors.md).
RAY_RUNTIME_ENV_ENV = "PILOTCLONE_RAY_RUNTIME_ENV"
#: What to install when Ray is missing.
RAY_INSTALL_HINT = "pip install pilotclone[ray]"

R = TypeVar("R")
#: A progress callback: ``progress(chunks_done, chunks_total)``.
Progress = Callable[[int, int], None]
#: Seconds to wait for a local worker process to exit (after a stop request, or a kill).
_REAP_S = 5.0


class ExecutorError(PilotcloneError, RuntimeError):
    """An executor that cannot run what it was given."""


class ExecutorUnavailableError(ExecutorError, ImportError):
    """An executor whose library is not installed (Ray without ``pilotclone[ray]``)."""


class ExecutorConnectError(ExecutorError, ConnectionError):
    """A Ray cluster that cannot be reached or started at the address given."""


class WorkerDiedError(ExecutorError):
    """A worker process (or a Ray node) died while running a chunk: killed, out of memory."""


def split_chunks(n_items: int, n_chunks: int) -> list[list[int]]:
    """The indices ``0 .. n_items-1`` in ``min(n_items, n_chunks)`` contiguous chunks whose
    sizes differ by at most one (the larger first, as :func:`numpy.array_split` makes them);
    at least one chunk. ``n_items`` must be >= 1."""
    if n_items < 1:
        raise ValueError(f"nothing to split: n_items must be >= 1, got {n_items}")
    k = max(1, min(int(n_items), int(n_chunks)))
    return [c.tolist() for c in np.array_split(np.arange(n_items), k)]


def _check_chunk_fn(fn: Callable[..., Any]) -> None:
    """Refuse a chunk function a worker could not import by name (a lambda, a nested
    function): it would run on one executor and fail on another."""
    target = fn.func if isinstance(fn, functools.partial) else fn
    qual = getattr(target, "__qualname__", "")
    if getattr(target, "__module__", None) is None or "<" in qual:
        raise ExecutorError(
            f"the chunk function {qual or target!r} must be a module-level function (a worker "
            "imports it by name); lambdas and nested functions cannot be sent to workers"
        )


def _one_kernel_thread() -> None:
    """One compiled-kernel thread per worker process (the processes already use the cores)."""
    import numba

    numba.set_num_threads(1)


def _run_chunk(fn: Callable[..., R], chunk: Any, *shared: Any) -> R:
    """What a Ray task runs: ``fn(*shared, chunk)`` on one compiled-kernel thread."""
    _one_kernel_thread()
    return fn(*shared, chunk)


class Executor:
    """Runs a stage's chunks and returns their results in order.

    Use as a context manager (or call :meth:`close`): a pool of processes, or a Ray the
    executor started, is released on exit. :attr:`parallelism` is how many chunks a stage
    should cut its work into (one per worker or cluster CPU)."""

    #: the executor's name (one of :data:`EXECUTORS`)
    name: str = ""

    @property
    def parallelism(self) -> int:
        """How many chunks run at once."""
        raise NotImplementedError

    def map_chunks(
        self,
        fn: Callable[..., R],
        chunks: Sequence[Any],
        *,
        shared: tuple[Any, ...] = (),
        progress: Progress | None = None,
    ) -> list[R]:
        """``[fn(*shared, c) for c in chunks]``, the chunks run in parallel, the results in
        the order of ``chunks``; ``progress(done, total)`` after each chunk. An exception
        raised by ``fn`` is raised here (the first in chunk order); a worker that died raises
        :class:`WorkerDiedError`."""
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """What the executor is, for reports and benchmarks."""
        return {"executor": self.name, "parallelism": self.parallelism}

    def close(self) -> None:
        """Release the workers (idempotent)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class _RemoteTraceback(Exception):
    """The traceback of an exception raised in a worker process (its ``__cause__``)."""

    def __init__(self, tb: str) -> None:
        super().__init__(tb)
        self.tb = tb

    def __str__(self) -> str:
        return f'\n"""\n{self.tb}"""'


def _worker_main(conn: Connection) -> None:
    """A local worker process: one compiled-kernel thread, then ``(k, fn, shared, chunk)``
    tasks from ``conn`` until an empty message (or the parent's end closing); each answered
    with ``(k, True, result)`` or ``(k, False, (exception, traceback text))``."""
    _one_kernel_thread()
    while True:
        try:
            msg = conn.recv_bytes()
        except (EOFError, OSError, KeyboardInterrupt):
            return
        if not msg:
            return
        k = -1
        try:
            k, head, chunk = pickle.loads(msg)
            fn, shared = pickle.loads(head)
            reply = pickle.dumps((k, True, fn(*shared, chunk)))
        except KeyboardInterrupt:
            return
        except BaseException as e:  # the caller gets it, as the pool gave it before
            tb = traceback.format_exc()
            try:
                reply = pickle.dumps((k, False, (e, tb)))
            except Exception:  # an exception that cannot be pickled: its text
                err = ExecutorError(f"{type(e).__name__}: {e} (not picklable, raised in a worker)")
                reply = pickle.dumps((k, False, (err, tb)))
        try:
            conn.send_bytes(reply)
        except (OSError, KeyboardInterrupt):
            return


def _signal_name(exitcode: int | None) -> str:
    """How a process ended, in words: ``killed by SIGKILL``, ``exited with code 1``."""
    if exitcode is None:
        return "stopped answering (still running)"
    if exitcode < 0:
        try:
            return f"was killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"was killed by signal {-exitcode}"
    return f"exited with code {exitcode}"


def _short(obj: Any, n: int = 60) -> str:
    text = repr(obj)
    return text if len(text) <= n else text[: n - 3] + "..."


class _Worker:
    """One spawned worker process and the parent's end of its pipe."""

    def __init__(self, ctx: Any, number: int) -> None:
        self.number = number
        self.conn, child = ctx.Pipe(duplex=True)
        self.process = ctx.Process(
            target=_worker_main, args=(child,), name=f"pilotclone-worker-{number}", daemon=True
        )
        self.process.start()
        child.close()  # the worker holds the only other end: its death reads as EOF here
        self.chunk: int | None = None
        self.served = 0  # results it returned

    def died(self, workers: int, n_chunks: int, chunks: Sequence[Any]) -> WorkerDiedError:
        """The error for this worker's death (it is reaped first, for its exit code)."""
        self.process.join(_REAP_S)
        how = _signal_name(self.process.exitcode)
        oom = " (killed, or out of memory)" if (self.process.exitcode or 0) < 0 else ""
        if self.chunk is None:
            doing = "while it waited for a chunk"
        else:
            doing = (
                f"while running chunk {self.chunk + 1} of {n_chunks} ({_short(chunks[self.chunk])})"
            )
        if self.served == 0:
            doing += ", before it had returned any result (perhaps while its interpreter started)"
        return WorkerDiedError(
            f"a worker process died{oom}: local worker {self.number} of {workers} "
            f"(pid {self.process.pid}) {how} {doing}; the other workers were stopped and "
            "no result of this stage was kept"
        )

    def stop(self, *, kill: bool) -> None:
        """Ask the worker to exit (or kill it), and reap it."""
        if kill:
            self.process.kill()
        else:
            with contextlib.suppress(OSError):
                self.conn.send_bytes(b"")
        self.process.join(_REAP_S)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(_REAP_S)
        self.conn.close()


class LocalExecutor(Executor):
    """This machine: in this process (``workers=1``), or on ``workers`` spawned processes,
    each with one compiled-kernel thread. The processes start at the first
    :meth:`map_chunks` and live until :meth:`close`.

    The pool is pilotclone's own, not :class:`concurrent.futures.ProcessPoolExecutor`: each
    worker has a pipe of its own (no lock shared between workers), and the parent waits on
    every worker's pipe and process sentinel at once, so a worker that dies at any moment
    (killed while its interpreter starts, mid-chunk, or idle) is seen at once and reported
    as a :class:`WorkerDiedError` naming the worker, its chunk and the signal; the other
    workers are stopped. (ProcessPoolExecutor could wait forever for a worker killed before
    it joined the pool, seen once in the reliability suite.)"""

    name = "local"

    def __init__(self, workers: int = 1) -> None:
        if not isinstance(workers, int | np.integer) or workers < 1:
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        self.workers = int(workers)
        self._pool: list[_Worker] = []

    @property
    def parallelism(self) -> int:
        return self.workers

    def _get_pool(self) -> list[_Worker]:
        if not self._pool:
            # spawn, not fork: the compiled kernels' OpenMP runtime is not fork-safe
            ctx = multiprocessing.get_context("spawn")
            try:
                for i in range(self.workers):
                    self._pool.append(_Worker(ctx, i + 1))
            except BaseException:
                self._abort()
                raise
        return self._pool

    def map_chunks(
        self,
        fn: Callable[..., R],
        chunks: Sequence[Any],
        *,
        shared: tuple[Any, ...] = (),
        progress: Progress | None = None,
    ) -> list[R]:
        _check_chunk_fn(fn)
        if self.workers == 1:
            results: list[R] = []
            for k, c in enumerate(chunks):
                results.append(fn(*shared, c))
                if progress:
                    progress(k + 1, len(chunks))
            return results
        head = pickle.dumps((fn, shared))
        pool = self._get_pool()
        try:
            return self._run(pool, head, chunks, progress)
        except BaseException:
            self._abort()  # a worker died, a chunk failed or we were interrupted
            raise

    def _run(
        self,
        pool: list[_Worker],
        head: bytes,
        chunks: Sequence[Any],
        progress: Progress | None,
    ) -> list[R]:
        n = len(chunks)
        todo = list(range(n))[::-1]  # popped from the end: chunk 0 first
        done: dict[int, Any] = {}
        errors: dict[int, BaseException] = {}
        for w in pool:
            w.chunk = None
            if not w.process.is_alive():
                raise w.died(self.workers, n, chunks)
        while len(done) < n:
            if errors:  # the first error in chunk order, once every chunk before it is done
                first = min(errors)
                if all(j in done for j in range(first)):
                    raise errors[first]
            for w in pool:
                if w.chunk is None and todo and not errors:
                    k = todo.pop()
                    w.chunk = k
                    try:
                        w.conn.send_bytes(pickle.dumps((k, head, chunks[k])))
                    except OSError:  # its end is closed: it died
                        raise w.died(self.workers, n, chunks) from None
            busy = [w for w in pool if w.chunk is not None]
            if not busy:  # errors left, nothing running: raise the first
                raise errors[min(errors)]
            waits = [w.conn for w in busy] + [w.process.sentinel for w in pool]
            ready = set(mp_connection.wait(waits))
            for w in pool:
                if w.chunk is not None and w.conn in ready:
                    try:
                        k, ok, payload = pickle.loads(w.conn.recv_bytes())
                    except (EOFError, OSError):
                        raise w.died(self.workers, n, chunks) from None
                    w.chunk = None
                    w.served += 1
                    if ok:
                        done[k] = payload
                        if progress:
                            progress(len(done), n)
                    else:
                        exc, tb = payload
                        exc.__cause__ = _RemoteTraceback(tb)
                        errors[k] = exc
            for w in pool:
                if w.process.sentinel in ready:  # gone, with or without a chunk
                    raise w.died(self.workers, n, chunks)
        return [done[k] for k in range(n)]

    def _abort(self) -> None:
        """Kill every worker (after a death, an error or an interrupt)."""
        pool, self._pool = self._pool, []
        for w in pool:
            w.stop(kill=True)

    def close(self) -> None:
        pool, self._pool = self._pool, []
        for w in pool:
            w.stop(kill=False)


def import_ray() -> Any:
    """Ray, or an :class:`ExecutorUnavailableError` saying how to install it."""
    try:
        import ray
    except ImportError as e:
        raise ExecutorUnavailableError(
            f"the Ray executor (--executor ray) needs Ray, which is not installed ({e}): "
            f"{RAY_INSTALL_HINT} "
            "(or pip install 'ray>=2.9'); --executor local runs on this machine without it"
        ) from None
    return ray


def _runtime_env() -> dict[str, Any] | None:
    """The runtime environment in :data:`RAY_RUNTIME_ENV_ENV` (JSON object), if set."""
    text = os.environ.get(RAY_RUNTIME_ENV_ENV)
    if not text:
        return None
    try:
        env = json.loads(text)
    except json.JSONDecodeError as e:
        raise ExecutorError(
            f"{RAY_RUNTIME_ENV_ENV} is not valid JSON ({e}); expected an object such as "
            '{"py_modules": ["src/pilotclone"], "pip": ["numba", "pyarrow"]}'
        ) from None
    if not isinstance(env, dict):
        raise ExecutorError(f"{RAY_RUNTIME_ENV_ENV} must be a JSON object, got {text!r}")
    return env


#: Seconds to wait for a Ray address to accept a connection before giving up (Ray itself
#: retries for minutes on an address where nothing listens).
CONNECT_TIMEOUT_S = 5.0


def _check_reachable(address: str, where: str) -> None:
    """Refuse at once (:class:`ExecutorConnectError`) a ``[ray://]host:port`` address where
    nothing accepts a TCP connection; other forms (``auto``) are left to Ray."""
    import socket

    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit():
        return
    try:
        socket.create_connection(
            (host.strip("[]") or "127.0.0.1", int(port)), CONNECT_TIMEOUT_S
        ).close()
    except OSError as e:
        raise ExecutorConnectError(
            f"cannot connect to {where}: nothing accepts connections at {hostport} ({e}); "
            f"start the cluster (`ray start --head`), give its address (--ray-address "
            f"ray://HOST:10001 or HOST:6379, or {RAY_ADDRESS_ENV}), or none to start a "
            "local Ray"
        ) from None


class RayExecutor(Executor):
    """A Ray cluster: ``address`` (``ray://host:10001`` through Ray Client, ``auto`` for a
    cluster started on this machine with ``ray start``, ``host:6379``), else the address in
    ``RAY_ADDRESS``, else a local Ray started here with ``workers`` CPUs (default: all).
    If Ray is already initialised in this process (a test, a notebook), it is used as it
    is. A Ray this executor started is shut down by :meth:`close`; a cluster it connected to
    is only disconnected from.

    Each chunk is one Ray task of one CPU; the shared arguments go to the object store once.
    :attr:`parallelism` is ``workers`` when given, else the cluster's CPUs."""

    name = "ray"

    def __init__(
        self,
        address: str | None = None,
        workers: int | None = None,
        *,
        runtime_env: dict[str, Any] | None = None,
    ) -> None:
        if workers is not None and (not isinstance(workers, int | np.integer) or workers < 1):
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        self.address = address or os.environ.get(RAY_ADDRESS_ENV) or None
        self.workers = None if workers is None else int(workers)
        self.runtime_env = runtime_env if runtime_env is not None else _runtime_env()
        self._ray = import_ray()
        self._connected = False
        self._owns = False
        self._remote: Any = None

    def _connect(self) -> Any:
        ray = self._ray
        if self._connected:
            return ray
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"logging_level": logging.WARNING}
            if self.runtime_env:
                kwargs["runtime_env"] = self.runtime_env
            if self.address and self.address != "local":
                where = f"the Ray cluster at {self.address!r}"
                _check_reachable(self.address, where)
                kwargs["address"] = self.address
            else:
                where = "a local Ray"
                kwargs.update(address="local", include_dashboard=False)
                if self.workers is not None:
                    kwargs["num_cpus"] = self.workers
            try:
                ray.init(**kwargs)
            except (ConnectionError, RuntimeError, ValueError, TimeoutError) as e:
                raise ExecutorConnectError(
                    f"cannot connect to {where}: {e}; give a reachable address "
                    f"(--ray-address ray://HOST:10001, or {RAY_ADDRESS_ENV}), or none to "
                    "start a local Ray"
                ) from None
            self._owns = True
        self._connected = True
        self._remote = ray.remote(num_cpus=1)(_run_chunk)
        return ray

    @property
    def parallelism(self) -> int:
        if self.workers is not None:
            return self.workers
        ray = self._connect()
        return max(1, int(ray.cluster_resources().get("CPU", 1)))

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d["address"] = self.address or "local"
        return d

    def map_chunks(
        self,
        fn: Callable[..., R],
        chunks: Sequence[Any],
        *,
        shared: tuple[Any, ...] = (),
        progress: Progress | None = None,
    ) -> list[R]:
        _check_chunk_fn(fn)
        ray = self._connect()
        refs_shared = [ray.put(s) for s in shared]
        refs = [self._remote.remote(fn, c, *refs_shared) for c in chunks]
        index = {r: k for k, r in enumerate(refs)}
        results: dict[int, R] = {}
        pending = list(refs)
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                results[index[ready[0]]] = ray.get(ready[0])  # a failed chunk raises now
                if progress:
                    progress(len(results), len(refs))
            return [results[k] for k in range(len(refs))]
        except ray.exceptions.RayTaskError as e:
            cause = getattr(e, "cause", None)
            # a user error raised by the chunk function is raised as itself (with the message
            # the local executor gives); a bug keeps Ray's error with the remote traceback
            if isinstance(cause, PilotcloneError | ValueError | OSError):
                raise cause from None
            raise
        except ray.exceptions.RayError as e:
            first = str(e).splitlines()[0] if str(e) else ""
            raise WorkerDiedError(
                f"a Ray worker or node died while running {len(chunks)} chunks "
                f"({type(e).__name__}: {first})"
            ) from None
        finally:
            for r in pending:  # chunks still running when another failed: not needed
                ray.cancel(r)

    def close(self) -> None:
        if self._connected and self._owns:
            self._ray.shutdown()
        self._connected = self._owns = False
        self._remote = None


def get_executor(name: str = "local", *, workers: int = 1, address: str | None = None) -> Executor:
    """The executor ``name`` (:data:`EXECUTORS`): ``local`` with ``workers`` processes, or
    ``ray`` at ``address`` (else ``RAY_ADDRESS``, else a local Ray), ``workers`` > 1 being
    its number of chunks (default: the cluster's CPUs). Ray is imported only for ``ray``;
    without it, an :class:`ExecutorUnavailableError` says ``pip install pilotclone[ray]``."""
    key = str(name).strip().lower()
    if key not in EXECUTORS:
        raise UnknownNameError("executor", name, EXECUTORS)
    if key == "local":
        if address is not None:
            raise ValueError("--ray-address goes with --executor ray, not --executor local")
        return LocalExecutor(workers)
    return RayExecutor(address, workers if workers > 1 else None)
