"""Monte Carlo experiments (SPEC §7.1): tasks, provenance, the run loop.

The random streams of a run are those of :mod:`possearch.seeding`; the executor (local
processes, or Dask) only computes; the client alone writes the database, one transaction
per finished run.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sqlite3
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from possearch.config.scenario import Scenario
from possearch.errors import ExperimentError
from possearch.experiment.executors import make_executor
from possearch.experiment.store import DB_NAME, SCHEMA_VERSION, Store, creating_path
from possearch.files import (
    ARRAY_BYTES,
    GEOJSON_BYTES,
    RASTER_BYTES,
    InputFileError,
    hash_input,
    own_directory,
)
from possearch.methods import check_tau_keys, parse_methods
from possearch.mission import fly
from possearch.mission.warm import warm
from possearch.provenance import git_commit
from possearch.records import RunRecord, Task, TaskFailure, record_from_result
from possearch.version import __version__
from possearch.world.build import world

DEFAULT_METHODS = ("possibilistic", "bayes-true", "bayes-mid")


#: what an executor ships to its workers once: the scenario of every point of the store
Points = tuple[Scenario, ...]


def run_task(points: Points, task: Task) -> RunRecord:
    """The unit of work an executor runs: one (point, method, run), stopping rule off."""
    sc = points[task.point]
    res = fly(sc, task.method, task.seed, task.run, task.steps, stop_epsilon=0.0)
    # a geographic area keeps each run's final maps: the report exports their means
    return record_from_result(res, task.run, task.seed, task.point, maps=world(sc).geo is not None)


def safe_task(points: Points, task: Task) -> RunRecord | TaskFailure:
    """:func:`run_task`, turning a deterministic failure into a record (no retry)."""
    try:
        return run_task(points, task)
    except Exception as exc:  # noqa: BLE001 - reported with its (method, run, seed)
        last = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return TaskFailure(task.method, task.run, task.seed, " ".join(last.split()), task.point)


def input_digest(*scenarios: Scenario) -> str:
    """SHA-256 of the files the scenarios read (mask, polygon, priors, no-fly zones,
    earlier searches), so a resume sees them change."""
    h = hashlib.sha256()
    for scenario in scenarios:
        a, p = scenario.area, scenario.prior
        zones = a.no_fly_file
        zone_limit = ARRAY_BYTES if zones and zones.lower().endswith(".npy") else GEOJSON_BYTES
        for path, limit in ((a.mask_file, ARRAY_BYTES), (a.polygon_file, GEOJSON_BYTES),
                            (p.file, ARRAY_BYTES), (p.raster, RASTER_BYTES),
                            (p.raster_hi, RASTER_BYTES), (zones, zone_limit),
                            (p.searched_file, GEOJSON_BYTES)):  # fmt: skip
            if path is not None:
                try:
                    hash_input(h, path, limit)
                except InputFileError as exc:
                    raise ExperimentError(f"{path}: {exc.problem}") from None
    return h.hexdigest()


@dataclass(frozen=True)
class Point:
    """One scenario of a store: an experiment has one (label ""), a sweep one per point."""

    label: str
    scenario: Scenario
    values: tuple[tuple[str, Any], ...] = ()  # (dotted key, value) of each axis


def points_digest(points: list[tuple[str, str]]) -> str:
    h = hashlib.sha256()
    for label, toml in points:
        h.update(f"{len(label)}:{label}{len(toml)}:{toml}".encode())
    return h.hexdigest()


def store_meta(
    kind: str,
    base: Scenario,
    points: list[Point],
    methods: list[str],
    runs: int,
    steps: int,
    seed: int,
    axes: str = "",
) -> tuple[dict[str, str], list[tuple[str, str]]]:
    """The meta table and the points table of a store (its identity for ``--resume``)."""
    rows = [(p.label, p.scenario.to_toml()) for p in points]
    meta = {
        "schema": SCHEMA_VERSION,
        "kind": kind,
        "config_toml": base.to_toml(),
        "axes": axes,
        "points_sha256": points_digest(rows),
        "inputs_sha256": input_digest(*(p.scenario for p in points)),
        "version": __version__,
        "git_commit": git_commit(),
        "seed": str(seed),
        "runs": str(runs),
        "steps": str(steps),
        "methods": ",".join(methods),
    }
    return meta, rows


@dataclass
class ExperimentOutcome:
    out_dir: Path
    computed: int
    skipped: int
    failures: list[TaskFailure] = field(default_factory=list)


def check_writable(out: Path) -> None:
    """Fail before any work if ``out`` cannot hold results."""
    probe = out / f".possearch-write-test.{os.getpid()}"
    try:
        out.mkdir(parents=True, exist_ok=True)
        with open(probe, "wb") as fh:
            fh.write(b"x" * 65536)
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as exc:
        raise ExperimentError(f"{out}: cannot write results here ({exc.strerror or exc})") from None
    finally:
        with contextlib.suppress(OSError):
            probe.unlink()  # nothing is left behind, whatever failed


def prepare(
    out: Path,
    meta: dict[str, str],
    points: list[tuple[str, str]],
    resume: bool,
) -> Store:
    """Open (``resume``) or create the database of an experiment or sweep in ``out``."""
    db = out / DB_NAME
    if resume and db.exists():
        check_writable(out)
        return Store.open_for_resume(db, meta, points)
    leftovers = {creating_path(db).name, creating_path(db).name + "-journal"}
    if out.exists() and any(p.name not in leftovers for p in out.iterdir()):
        what = "holds no experiment database" if not db.exists() else "holds an experiment"
        raise ExperimentError(
            f"{out}: directory is not empty and {what}; "
            + ("pass --resume to continue it" if db.exists() else "choose an empty or new one")
        )
    check_writable(out)
    return Store.create(db, meta, points)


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
    methods = parse_methods(",".join(methods))
    check_tau_keys(scenario)
    points = [Point("", scenario)]
    meta, rows = store_meta("experiment", scenario, points, methods, runs, steps, seed)
    return run_points(out, points, meta, rows, methods, runs, steps, seed, workers, resume,
                      scheduler, progress, on_failure)  # fmt: skip


def run_points(
    out: Path,
    points: list[Point],
    meta: dict[str, str],
    rows: list[tuple[str, str]],
    methods: list[str],
    runs: int,
    steps: int,
    seed: int,
    workers: int = 1,
    resume: bool = False,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_failure: Callable[[TaskFailure], None] | None = None,
) -> ExperimentOutcome:
    """Run every (point, method, run) not yet in the store and commit each as it ends.

    Tasks go run by run (every point and method of run 0, then run 1, ...), so a sweep
    stopped part-way has whole paired runs at every point.
    """
    _make_dir(out)
    with own_directory(out):
        store = prepare(out, meta, rows, resume)
        try:
            return _run(store, out, points, methods, runs, steps, seed, workers, scheduler,
                        progress, on_failure)  # fmt: skip
        finally:
            store.close()


def _make_dir(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ExperimentError(f"{out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ExperimentError(f"{out}: cannot write results here ({exc.strerror or exc})") from None


def _run(store, out, points, methods, runs, steps, seed, workers, scheduler, progress,
         on_failure) -> ExperimentOutcome:  # fmt: skip
    done = store.done()
    tasks = [
        Task(m, r, seed, steps, p)
        for r in range(runs)
        for p in range(len(points))
        for m in methods
        if (p, m, r) not in done
    ]
    outcome = ExperimentOutcome(out, 0, len(done))
    if progress:
        progress(0, len(tasks))
    if not tasks:
        return outcome
    scenarios: Points = tuple(p.scenario for p in points)
    # never more workers than tasks (a process per task beyond that only costs)
    n_workers = min(workers, len(tasks))
    if scheduler is None and n_workers > 1:
        # forked workers inherit what the parent compiled: compile (or load) once, here
        pairs = dict.fromkeys((t.point, t.method) for t in tasks)
        warm((scenarios[p], m) for p, m in pairs)
    executor = make_executor(n_workers, scheduler)
    try:
        for i, res in enumerate(executor.map_unordered(safe_task, tasks, scenarios), 1):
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


def _commit(store: Store, rec: RunRecord) -> None:
    try:
        store.commit_run(rec)
    except sqlite3.Error as exc:
        where = f" at point {rec.point}" if rec.point else ""
        raise ExperimentError(
            f"{store.path}: cannot commit run {rec.run} of {rec.method}{where} ({exc}); "
            "every run committed before it is safe, resume with --resume"
        ) from None
