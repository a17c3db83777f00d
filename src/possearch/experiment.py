"""Monte Carlo experiments (SPEC §7.1): seeds, tasks, executors, persistence.

Run ``i`` of an experiment with seed ``S`` draws

- its targets from ``SeedSequence(S, spawn_key=(i, 0))``: the same for every method
  (common random numbers);
- its sensing (detections, noise, false alarms) from ``SeedSequence(S, spawn_key=(i, 1,
  crc32(method)))``;
- its start jitter from ``SeedSequence(S, spawn_key=(i, 2))``: the same for every method.

So a result depends only on (config, seed, method, run), never on the number of workers or
the order in which runs finish. ``possearch run --seed S`` flies run 0 of seed ``S``.

The executor (local processes, or Dask) only computes; the client alone writes the
database, one transaction per finished run.
"""

from __future__ import annotations

import os
import subprocess
import sys
import traceback
import zlib
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from possearch import __version__
from possearch.errors import ExperimentError
from possearch.methods import check_method
from possearch.mission import STEP_COLUMNS, MissionResult, place_targets, run_mission, start_pose
from possearch.scenario import Scenario
from possearch.store import DB_NAME, SCHEMA_VERSION, RunRecord, Store, creating_path

DEFAULT_METHODS = ("possibilistic", "bayes-true", "bayes-mid")


def streams(
    seed: int, run: int, method: str
) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
    """The (targets, sensing, jitter) generators of one (run, method) (SPEC §7.1)."""
    code = zlib.crc32(method.encode("utf-8"))
    return (
        np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(run, 0))),
        np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(run, 1, code))),
        np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(run, 2))),
    )


def fly(
    scenario: Scenario, method: str, seed: int, run: int = 0, steps: int | None = None, **kw
) -> MissionResult:
    """One mission of ``method`` on run ``run`` of seed ``seed``, with its own streams."""
    rng_targets, rng_sense, rng_jitter = streams(seed, run, method)
    targets = place_targets(rng_targets, scenario)
    start = start_pose(scenario, rng_jitter)
    return run_mission(scenario, method, targets, rng_sense, start=start, steps=steps, **kw)


def run_task(scenario: Scenario, method: str, run: int, seed: int, steps: int) -> RunRecord:
    """The unit of work an executor runs: one (method, run), stopping rule off."""
    res = fly(scenario, method, seed, run, steps, stop_epsilon=0.0)
    return RunRecord(
        method=method,
        run=run,
        seed=seed,
        start=(res.start.x, res.start.y, res.start.theta),
        targets=res.targets.tolist(),
        columns={c: res.columns[c].tolist() for c in STEP_COLUMNS},
    )


@dataclass
class TaskFailure:
    method: str
    run: int
    seed: int
    message: str


def safe_task(
    scenario: Scenario, method: str, run: int, seed: int, steps: int
) -> RunRecord | TaskFailure:
    """:func:`run_task`, turning a deterministic failure into a record (no retry)."""
    try:
        return run_task(scenario, method, run, seed, steps)
    except Exception as exc:  # noqa: BLE001 - reported with its (method, run, seed)
        last = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return TaskFailure(method, run, seed, last)


Task = tuple[str, int]


class Executor:
    """Runs tasks and yields their results as they finish (any order)."""

    def map_unordered(
        self, fn: Callable[..., RunRecord | TaskFailure], tasks: list[Task], *args
    ) -> Iterator[RunRecord | TaskFailure]:
        raise NotImplementedError

    def close(self) -> None:
        pass


class SerialExecutor(Executor):
    def map_unordered(self, fn, tasks, *args):
        scenario, seed, steps = args
        for m, r in tasks:
            yield fn(scenario, m, r, seed, steps)


class ProcessExecutor(Executor):
    """Local process pool; keeps at most ``2 * workers`` tasks in flight."""

    def __init__(self, workers: int) -> None:
        import multiprocessing as mp

        ctx = mp.get_context("fork") if sys.platform.startswith("linux") else None
        self.workers = workers
        self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)

    def map_unordered(self, fn, tasks, *args):
        scenario, seed, steps = args
        pending: set[Future] = set()
        it = iter(tasks)
        try:
            while True:
                while len(pending) < 2 * self.workers:
                    try:
                        m, r = next(it)
                    except StopIteration:
                        break
                    pending.add(self.pool.submit(fn, scenario, m, r, seed, steps))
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


def make_executor(workers: int, scheduler: str | None) -> Executor:
    if scheduler:
        from possearch.cluster import DaskExecutor

        return DaskExecutor(scheduler)
    if workers <= 1:
        return SerialExecutor()
    return ProcessExecutor(workers)


def git_commit() -> str:
    """The commit of the source tree possearch runs from, or 'unknown'."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    sha = out.stdout.strip()
    return sha if out.returncode == 0 and len(sha) == 40 else "unknown"


def experiment_meta(
    scenario: Scenario, methods: list[str], runs: int, steps: int, seed: int
) -> dict[str, str]:
    return {
        "schema": SCHEMA_VERSION,
        "config_toml": scenario.to_toml(),
        "version": __version__,
        "git_commit": git_commit(),
        "seed": str(seed),
        "runs": str(runs),
        "steps": str(steps),
        "methods": ",".join(methods),
    }


@dataclass
class ExperimentOutcome:
    out_dir: Path
    computed: int
    skipped: int
    failures: list[TaskFailure] = field(default_factory=list)


def check_writable(out: Path) -> None:
    """Fail before any work if ``out`` cannot hold results."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".possearch-write-test"
        with open(probe, "wb") as fh:
            fh.write(b"x" * 65536)
            fh.flush()
            os.fsync(fh.fileno())
        probe.unlink()
    except OSError as exc:
        raise ExperimentError(f"{out}: cannot write results here ({exc.strerror or exc})") from None


def prepare(
    out: Path,
    scenario: Scenario,
    methods: list[str],
    runs: int,
    steps: int,
    seed: int,
    resume: bool,
) -> Store:
    """Open (``resume``) or create the experiment database in ``out``."""
    for m in methods:
        check_method(m, "--methods")
    meta = experiment_meta(scenario, methods, runs, steps, seed)
    db = out / DB_NAME
    if resume and db.exists():
        check_writable(out)
        return Store.open_for_resume(db, meta)
    leftovers = {creating_path(db).name, creating_path(db).name + "-journal"}
    if out.exists() and any(p.name not in leftovers for p in out.iterdir()):
        what = "holds no experiment database" if not db.exists() else "holds an experiment"
        raise ExperimentError(
            f"{out}: directory is not empty and {what}; "
            + ("pass --resume to continue it" if db.exists() else "choose an empty or new one")
        )
    check_writable(out)
    return Store.create(db, meta)


def run_experiment(
    scenario: Scenario,
    out: Path,
    methods: Iterable[str] = DEFAULT_METHODS,
    runs: int = 100,
    steps: int = 220,
    seed: int = 0,
    workers: int = 1,
    resume: bool = False,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_failure: Callable[[TaskFailure], None] | None = None,
) -> ExperimentOutcome:
    """Run every (method, run) not yet in ``out/runs.sqlite`` and commit each as it ends.

    ``progress(done, total)`` is called after every committed run.
    """
    methods = list(methods)
    store = prepare(out, scenario, methods, runs, steps, seed, resume)
    try:
        done = store.done()
        tasks = [(m, r) for r in range(runs) for m in methods if (m, r) not in done]
        outcome = ExperimentOutcome(out, 0, len(done))
        if progress:
            progress(0, len(tasks))
        if tasks:
            executor = make_executor(workers, scheduler)
            try:
                for i, res in enumerate(
                    executor.map_unordered(safe_task, tasks, scenario, seed, steps), 1
                ):
                    if isinstance(res, TaskFailure):
                        outcome.failures.append(res)
                        if on_failure:
                            on_failure(res)
                    else:
                        _commit(store, res)
                        outcome.computed += 1
                    if progress:
                        progress(i, len(tasks))
            finally:
                executor.close()
        return outcome
    finally:
        store.close()


def _commit(store: Store, rec: RunRecord) -> None:
    import sqlite3

    try:
        store.commit_run(rec)
    except sqlite3.Error as exc:
        raise ExperimentError(
            f"{store.path}: cannot commit run {rec.run} of {rec.method} ({exc}); "
            "every run committed before it is safe, resume with --resume"
        ) from None
