"""Executors: where the tasks of an experiment run. They compute; only the client writes.

Every executor has the same interface: :meth:`Executor.map_unordered` takes a function,
the tasks and what every task reads (the scenarios of the store's points, shipped to each
worker once), and yields each task's result as it finishes (any order).
``SerialExecutor`` runs in this process, ``ProcessExecutor`` in a local process pool,
``DaskExecutor`` on a Dask cluster (optional extra ``cluster``): a worker that dies
mid-task is handled by Dask (its tasks are rescheduled); a task that fails
deterministically comes back as a :class:`~possearch.records.TaskFailure`.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any

from possearch._process import become_child
from possearch.errors import ConfigError, PossearchError
from possearch.records import RunRecord, Task, TaskFailure

#: a task function: (what every task reads, the task) -> its record
TaskFn = Callable[[Any, Task], RunRecord | TaskFailure]
INSTALL = "pip install 'possearch[cluster]'"


class Executor:
    """Runs tasks and yields their results as they finish (any order)."""

    def map_unordered(
        self, fn: TaskFn, tasks: list[Task], shared: Any
    ) -> Iterator[RunRecord | TaskFailure]:
        raise NotImplementedError

    def close(self) -> None:
        pass


class SerialExecutor(Executor):
    def map_unordered(self, fn, tasks, shared):
        for t in tasks:
            yield fn(shared, t)


def _worker_init(parent: int) -> None:
    """Set up a pool worker: it dies with its parent, however the parent dies.

    On Linux the kernel sends the worker SIGKILL when the parent exits (prctl
    PR_SET_PDEATHSIG), so a ``kill -9`` of ``possearch experiment`` leaves no orphans; a
    parent already gone before that call is caught by the ``getppid`` check. Ctrl-C is the
    parent's to handle (it cancels what is pending and waits for the runs in progress), and
    the parent's SIGTERM / SIGHUP handlers inherited through fork are reset.
    """
    become_child(parent)


class ProcessExecutor(Executor):
    """Local process pool; keeps at most ``2 * workers`` tasks in flight."""

    def __init__(self, workers: int) -> None:
        import multiprocessing as mp

        ctx = mp.get_context("fork") if sys.platform.startswith("linux") else None
        self.workers = workers
        self.pool = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=ctx,
            initializer=_worker_init,
            initargs=(os.getpid(),),
        )

    def map_unordered(self, fn, tasks, shared):
        pending: set[Future] = set()
        it = iter(tasks)
        try:
            while True:
                while len(pending) < 2 * self.workers:
                    try:
                        t = next(it)
                    except StopIteration:
                        break
                    pending.add(self.pool.submit(fn, shared, t))
                if not pending:
                    return
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    yield f.result()
        finally:
            for f in pending:
                f.cancel()

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


def check_scheduler(address: str) -> None:
    """Refuse a malformed address, or a missing extra, before any work."""
    if address.startswith("local:"):
        n = address.split(":", 1)[1]
        if not n.isdigit() or int(n) < 1:
            raise ConfigError(
                "--scheduler",
                "bad local cluster size",
                address,
                "local:N with N >= 1, or tcp://HOST:PORT",
            )
    elif not (address.startswith("tcp://") or address.startswith("tls://")):
        raise ConfigError(
            "--scheduler", "not a scheduler address", address, "tcp://HOST:PORT or local:N"
        )
    else:
        host, _, port = address.split("://", 1)[1].rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ConfigError(
                "--scheduler", "no host or port", address, "tcp://HOST:PORT, port 1-65535"
            )
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise PossearchError(
            f"--scheduler needs Dask distributed, which is not installed: {INSTALL}"
        ) from None


#: above CRITICAL: Dask's messages (it logs lost connections at CRITICAL with tracebacks)
SILENT = logging.CRITICAL + 10


def _quiet_dask() -> None:
    """Silence every logger of Dask and its event loop (possearch reports in one line)."""
    for name in list(logging.root.manager.loggerDict):
        if name.split(".", 1)[0] in ("distributed", "tornado", "asyncio", "dask"):
            logging.getLogger(name).setLevel(SILENT)


class ClusterLost(PossearchError):
    """The Dask scheduler went away mid-experiment (finished runs are committed)."""


class DaskExecutor(Executor):
    """Submit tasks to a Dask scheduler (``tcp://...``) or a ``LocalCluster`` (``local:N``).

    Dask's own logging is kept below errors (possearch reports in one line), and a local
    cluster's worker processes start with Ctrl-C ignored, so that the client alone handles
    it and closes the cluster.
    """

    def __init__(self, address: str, connect_timeout_s: float = 30.0) -> None:
        check_scheduler(address)
        import dask
        from distributed import Client, LocalCluster

        _quiet_dask()
        # a lost scheduler is reported after a few seconds of retries, not minutes
        dask.config.set({"distributed.comm.timeouts.connect": "5s"})
        self.address = address
        self.cluster = None
        try:
            if address.startswith("local:"):
                n = int(address.split(":", 1)[1])
                previous = signal.signal(signal.SIGINT, signal.SIG_IGN)  # inherited: ignored
                try:
                    self.cluster = LocalCluster(
                        n_workers=n,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=None,
                        host="127.0.0.1",
                        silence_logs=SILENT,
                    )
                    _quiet_dask()  # the scheduler's loggers exist now
                finally:
                    signal.signal(signal.SIGINT, previous)
                self.client = Client(self.cluster)
            else:
                self.client = Client(address, timeout=connect_timeout_s)
        except Exception as exc:  # noqa: BLE001 - any failure to connect is one line
            if self.cluster is not None:
                self.cluster.close()
            reason = " ".join(f"{type(exc).__name__}: {exc}".split())[:200]
            raise PossearchError(f"--scheduler: cannot connect to {address} ({reason})") from None

    def _lost(self) -> bool:
        """True when the scheduler no longer answers."""
        try:
            return self.client.status not in ("running", "connecting") or not bool(
                self.client.run_on_scheduler(lambda: True)
            )
        except Exception:  # noqa: BLE001 - any failure to reach it means it is gone
            return True

    def map_unordered(self, fn, tasks, shared):
        from distributed import as_completed

        shared_f = self.client.scatter(shared, broadcast=True)
        futures = [
            self.client.submit(
                fn,
                shared_f,
                t,
                pure=False,
                key=f"possearch-{t.point}-{t.method}-{t.run}-{t.seed}",
            )
            for t in tasks
        ]
        keyed = {f.key: t for f, t in zip(futures, tasks, strict=True)}
        done = 0
        try:
            for fut in as_completed(futures):
                try:
                    result = fut.result()
                except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker after retries
                    if self._lost():
                        raise ClusterLost(
                            f"--scheduler: lost the Dask scheduler at {self.address} after "
                            f"{done} runs; every finished run is saved (continue with "
                            "--resume once it is back)"
                        ) from None
                    t = keyed[fut.key]
                    reason = " ".join(f"{type(exc).__name__}: {exc}".split())[:300]
                    yield TaskFailure(t.method, t.run, t.seed, reason, t.point)
                    continue
                done += 1
                yield result
        finally:
            for f in futures:
                with contextlib.suppress(Exception):
                    f.release()

    def close(self) -> None:
        _quiet_dask()
        with contextlib.suppress(Exception):  # a lost scheduler cannot be told goodbye
            self.client.close(timeout=5)
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close(timeout=10)


def make_executor(workers: int, scheduler: str | None) -> Executor:
    if scheduler:
        return DaskExecutor(scheduler)
    if workers <= 1:
        return SerialExecutor()
    return ProcessExecutor(workers)
