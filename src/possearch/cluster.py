"""Running experiment tasks on a Dask distributed cluster (optional extra ``cluster``).

One task per (method, run) is submitted; results stream back as they finish and the
client commits them, exactly as with the local executor. A worker that dies mid-task is
handled by Dask (the scheduler reschedules its tasks on other workers); a task that fails
deterministically comes back as a :class:`~possearch.experiment.TaskFailure`, is reported,
and is not retried.
"""

from __future__ import annotations

from collections.abc import Iterator

from possearch.errors import ConfigError, PossearchError
from possearch.experiment import Executor, RunRecord, TaskFailure

INSTALL = "pip install 'possearch[cluster]'"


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
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise PossearchError(
            f"--scheduler needs Dask distributed, which is not installed: {INSTALL}"
        ) from None


class DaskExecutor(Executor):
    """Submit tasks to a Dask scheduler (``tcp://...``) or a ``LocalCluster`` (``local:N``)."""

    def __init__(self, address: str, connect_timeout_s: float = 30.0) -> None:
        check_scheduler(address)
        from distributed import Client, LocalCluster

        self.cluster = None
        try:
            if address.startswith("local:"):
                n = int(address.split(":", 1)[1])
                self.cluster = LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    host="127.0.0.1",
                )
                self.client = Client(self.cluster)
            else:
                self.client = Client(address, timeout=connect_timeout_s)
        except OSError as exc:
            if self.cluster is not None:
                self.cluster.close()
            raise PossearchError(f"--scheduler: cannot connect to {address} ({exc})") from None

    def map_unordered(self, fn, tasks, *args) -> Iterator[RunRecord | TaskFailure]:
        from distributed import as_completed

        scenario, seed, steps = args
        scenario_f = self.client.scatter(scenario, broadcast=True)
        futures = [
            self.client.submit(
                fn, scenario_f, m, r, seed, steps, pure=False, key=f"possearch-{m}-{r}-{seed}"
            )
            for m, r in tasks
        ]
        keyed = {f.key: (m, r) for f, (m, r) in zip(futures, tasks, strict=True)}
        try:
            for fut in as_completed(futures):
                try:
                    yield fut.result()
                except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker after retries
                    m, r = keyed[fut.key]
                    yield TaskFailure(m, r, seed, f"{type(exc).__name__}: {exc}")
        finally:
            for f in futures:
                f.release()

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()
