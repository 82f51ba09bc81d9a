"""Executors for Monte Carlo runs: map a picklable ``fn(payload, task)`` over tasks.

Each executor yields every outcome as it completes. The payload (the loaded mission) is shipped
once per worker, not once per task. Three executors exist:

* :class:`SerialExecutor` - in this process (``--workers 1``);
* :class:`PoolExecutor` - a local process pool (the default, all cores); a worker that dies is
  survived: the runs it may have held are retried one at a time, in isolation, and only the run
  that kills its worker again is reported failed;
* :class:`DaskExecutor` - a ``dask.distributed`` cluster (``--scheduler tcp://HOST:PORT``).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Protocol

from reflectorcli.errors import UsageError

__all__ = [
    "Outcome",
    "Executor",
    "SerialExecutor",
    "WINDOW_PER_WORKER",
    "default_workers",
    "PoolExecutor",
    "DaskExecutor",
    "make_executor",
]


@dataclass(frozen=True)
class Outcome:
    """One completed task as an executor reports it: its position in the task list and its
    value, or the exception that prevented it (a dead worker, a lost connection)."""

    position: int
    value: Any = None
    error: BaseException | None = None


# ================================================================================== executors


class Executor(Protocol):
    """Runs ``fn(payload, task)`` for every task and yields :class:`Outcome` as they complete.

    ``fn`` must be a module-level (picklable) function; ``payload`` is shipped to each worker
    once. Closing the iterator early (``break``, an exception, Ctrl-C) cancels what has not run.
    """

    workers: int
    name: str

    def map_unordered(self, fn: Callable[[Any, Any], Any], payload: Any,
                      tasks: Sequence[Any]) -> Iterator[Outcome]: ...

    def close(self) -> None: ...


class SerialExecutor:
    """Everything in this process, in task order (``--workers 1``)."""

    workers = 1
    name = "serial"

    def map_unordered(self, fn: Callable[[Any, Any], Any], payload: Any,
                      tasks: Sequence[Any]) -> Iterator[Outcome]:
        for k, task in enumerate(tasks):
            try:
                yield Outcome(k, fn(payload, task))
            except Exception as exc:  # fn should catch its own errors; this is the last line
                yield Outcome(k, error=exc)

    def close(self) -> None:
        pass

    def __enter__(self) -> SerialExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


#: Modules a fork server imports before it forks pool workers.
_PRELOAD = ("reflectorcli.studies.batch", "reflectorcli.studies.tuning", "reflectorcli.sim")

# The payload a pool worker received at start-up (set by _init_worker in the worker process).
_WORKER_PAYLOAD: Any = None


def _init_worker(payload: Any) -> None:
    global _WORKER_PAYLOAD
    _WORKER_PAYLOAD = payload
    # Ctrl-C reaches the whole process group; only the parent decides what to do with it, so
    # workers ignore it and are terminated by the parent when the batch is abandoned.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _call_in_worker(fn: Callable[[Any, Any], Any], task: Any) -> Any:
    return fn(_WORKER_PAYLOAD, task)


#: Tasks kept submitted per worker (the rest wait in this process).
WINDOW_PER_WORKER = 4
#: How often a waiting batch looks at the Ctrl-C flag (seconds).
_POLL_S = 0.1


@contextmanager
def _deferred_sigint() -> Iterator[threading.Event]:
    """While waiting on pool futures, Ctrl-C only sets a flag that the loop checks at safe
    points: a KeyboardInterrupt raised inside ``concurrent.futures.wait`` can leave the
    futures' locks held, and the pool's manager thread then hangs the interpreter at exit."""
    flag = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return
    previous = signal.getsignal(signal.SIGINT)

    def on_sigint(signum: int, frame: Any) -> None:
        flag.set()

    signal.signal(signal.SIGINT, on_sigint)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)


def _check(flag: threading.Event) -> None:
    if flag.is_set():
        raise KeyboardInterrupt


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


class PoolExecutor:
    """A local process pool of ``workers`` processes.

    Workers are forked when this process has no other threads (fast: they inherit the loaded
    modules and the payload without pickling), else started from a fork server (safe with
    threads). At most ``WINDOW_PER_WORKER x workers`` tasks are submitted at a time. A worker
    that dies breaks the pool: the runs that were in flight are retried one by one in a fresh
    single-worker pool - a run that kills that worker too is reported as failed - and the rest
    continue in a new pool. Ctrl-C is taken at safe points only (see ``_deferred_sigint``).
    """

    name = "pool"

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise UsageError(f"--workers must be at least 1, not {workers}")
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None
        self._payload: Any = None

    def _context(self) -> multiprocessing.context.BaseContext:
        if threading.active_count() == 1 and "fork" in multiprocessing.get_all_start_methods():
            return multiprocessing.get_context("fork")
        if "forkserver" in multiprocessing.get_all_start_methods():
            ctx = multiprocessing.get_context("forkserver")
            # the server imports the simulator once and forks every worker from it; the default
            # (preloading __main__) would import whatever program runs us, in every server
            ctx.set_forkserver_preload(list(_PRELOAD))
            return ctx
        return multiprocessing.get_context("spawn")

    def _new_pool(self, payload: Any, workers: int) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(max_workers=workers, mp_context=self._context(),
                                   initializer=_init_worker, initargs=(payload,))

    def start(self, payload: Any) -> None:
        """Start the workers now (before e.g. a progress-bar thread exists, so they can fork)."""
        if self._pool is not None and self._payload is payload:
            return
        self.close()
        self._payload = payload
        self._pool = self._new_pool(payload, self.workers)
        # a no-op per worker makes the processes exist now, not at the first real task
        for f in [self._pool.submit(int) for _ in range(self.workers)]:
            f.result()

    def map_unordered(self, fn: Callable[[Any, Any], Any], payload: Any,
                      tasks: Sequence[Any]) -> Iterator[Outcome]:
        self.start(payload)
        with _deferred_sigint() as stop:
            yield from self._run(fn, payload, tasks, stop)

    def _run(self, fn: Callable[[Any, Any], Any], payload: Any, tasks: Sequence[Any],
             stop: threading.Event) -> Iterator[Outcome]:
        # A sliding window of submitted tasks: memory stays flat for any number of runs, and a
        # dead worker can only have taken one of the window's tasks.
        window = WINDOW_PER_WORKER * self.workers
        todo = list(range(len(tasks)))  # not yet submitted, in order
        while True:
            assert self._pool is not None
            pool = self._pool
            inflight: dict[Future[Any], int] = {}
            broken = False
            try:
                while todo or inflight:
                    while todo and len(inflight) < window:
                        k = todo.pop(0)
                        inflight[pool.submit(_call_in_worker, fn, tasks[k])] = k
                    _check(stop)
                    done, _ = wait(inflight, timeout=_POLL_S, return_when=FIRST_COMPLETED)
                    for f in sorted(done, key=lambda f: inflight[f]):
                        k = inflight[f]
                        try:
                            value = f.result()
                        except BrokenProcessPool:
                            broken = True
                            continue
                        except Exception as exc:  # fn let an error escape, or it did not pickle
                            del inflight[f]
                            yield Outcome(k, error=exc)
                        else:
                            del inflight[f]
                            yield Outcome(k, value)
                        _check(stop)
                    if broken:
                        break
            except BaseException:
                self._abandon()
                raise
            if not broken:
                return
            # Which task killed its worker is unknown, but it was one of those in flight: retry
            # them alone, one by one (a task that kills that worker too has failed), then go on.
            suspects = sorted(inflight.values())
            self._abandon()
            for k in suspects:
                yield self._isolated(fn, payload, tasks[k], k)
                _check(stop)
            self._pool = self._new_pool(payload, self.workers)

    def _isolated(self, fn: Callable[[Any, Any], Any], payload: Any, task: Any, k: int) -> Outcome:
        pool = self._new_pool(payload, 1)
        try:
            return Outcome(k, pool.submit(_call_in_worker, fn, task).result())
        except BrokenProcessPool:
            return Outcome(k, error=RuntimeError("the worker process running this run died "
                                                 "(crash or out of memory)"))
        except Exception as exc:
            return Outcome(k, error=exc)
        except BaseException:
            _terminate(pool)
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    def _abandon(self) -> None:
        """Stop now: cancel what has not started and end the workers still running a task."""
        if self._pool is not None:
            _terminate(self._pool)
            self._pool = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        self._payload = None

    def __enter__(self) -> PoolExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        if exc and exc[0] is not None:
            self._abandon()
        self.close()


def _terminate(pool: ProcessPoolExecutor) -> None:
    # ProcessPoolExecutor has no public way to stop a running task; the worker processes are
    # ours, so end them by their handles (never by name), then reap the pool.
    procs = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=5)


class DaskExecutor:
    """Runs on a ``dask.distributed`` cluster: ``address`` of its scheduler (``tcp://HOST:PORT``).

    The mission is scattered to every worker once; each run is one task. Results are the same
    as locally because every run carries its own seed and overrides.
    """

    name = "dask"

    def __init__(self, address: str, *, timeout_s: float = 10.0) -> None:
        if not address or ("://" not in address and ":" not in address):
            raise UsageError(f"scheduler address '{address}' is not of the form tcp://HOST:PORT")
        _probe_tcp(address, timeout_s)
        try:
            from dask.distributed import Client
        except ImportError:  # pragma: no cover - dask is a dependency
            raise UsageError("--scheduler needs dask.distributed, which is not installed",
                             hint="pip install 'dask[distributed]'") from None
        try:
            self._client = Client(address, timeout=f"{timeout_s}s", set_as_default=False)  # type: ignore[no-untyped-call]
        except (OSError, TimeoutError, ValueError) as exc:
            raise UsageError(f"cannot connect to the Dask scheduler at {address}: {exc}",
                             hint="start one with 'dask scheduler' and 'dask worker ADDRESS', or drop --scheduler") from None
        self.address = address
        try:  # a scheduler without workers would take the runs and never run them
            self._client.wait_for_workers(1, timeout=timeout_s)
        except (TimeoutError, OSError):
            self._client.close()  # type: ignore[no-untyped-call]
            raise UsageError(f"the Dask scheduler at {address} has no workers",
                             hint=f"start some with 'dask worker {address}'") from None
        info = self._client.scheduler_info()
        nthreads = sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values())
        self.workers = max(1, nthreads)
        self._scattered: tuple[Any, Any] | None = None

    def map_unordered(self, fn: Callable[[Any, Any], Any], payload: Any,
                      tasks: Sequence[Any]) -> Iterator[Outcome]:
        from dask.distributed import as_completed

        if self._scattered is None or self._scattered[0] is not payload:
            self._scattered = (payload, self._client.scatter(payload, broadcast=True, hash=False))  # type: ignore[no-untyped-call]
        remote = self._scattered[1]
        futures = [self._client.submit(fn, remote, t, pure=False) for t in tasks]
        position = {f.key: k for k, f in enumerate(futures)}
        try:
            for f in as_completed(futures, loop=self._client.loop):  # type: ignore[no-untyped-call]
                k = position[f.key]
                try:
                    value = f.result()
                except Exception as exc:  # a killed worker, a lost connection
                    yield Outcome(k, error=exc)
                else:
                    yield Outcome(k, value)
                f.release()
        finally:
            unfinished = [f for f in futures if not f.done()]  # type: ignore[no-untyped-call]
            if unfinished:
                self._client.cancel(unfinished)  # type: ignore[no-untyped-call]

    def close(self) -> None:
        self._scattered = None
        self._client.close()  # type: ignore[no-untyped-call]

    def __enter__(self) -> DaskExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _probe_tcp(address: str, timeout_s: float) -> None:
    """Fail at once when nothing listens at a tcp:// address (Dask itself retries until its
    timeout, which makes a typo in the port cost seconds)."""
    import socket
    from urllib.parse import urlsplit

    if not address.startswith("tcp://"):
        return
    try:
        parts = urlsplit(address)
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if not host or port is None:
        raise UsageError(f"scheduler address '{address}' is not of the form tcp://HOST:PORT")
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except OSError as exc:
        raise UsageError(f"cannot connect to the Dask scheduler at {address}: {exc.strerror or exc}",
                         hint="start one with 'dask scheduler' and 'dask worker ADDRESS', or drop --scheduler") from None


def make_executor(workers: int | None = None, scheduler: str | None = None) -> SerialExecutor | PoolExecutor | DaskExecutor:
    """The executor the command line asks for: Dask when ``scheduler`` is given, else a local
    pool of ``workers`` processes (default: all cores), or this process for one worker."""
    if scheduler:
        return DaskExecutor(scheduler)
    n = default_workers() if workers is None else workers
    if n < 1:
        raise UsageError(f"--workers must be at least 1, not {n}")
    return SerialExecutor() if n == 1 else PoolExecutor(n)


