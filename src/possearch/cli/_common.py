"""What several commands do: read the scenario, check the output directory, run an
experiment's executor."""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

from possearch.cli._signals import raise_pending
from possearch.errors import ExperimentError


def load_scenario(preset: str | None, config: Path | None, sets: Sequence[str] = ()):
    from possearch.config.scenario import load_config
    from possearch.methods import check_tau_keys

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sc = load_config(preset, config, sets)
        check_tau_keys(sc)
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    return sc


def _check_out(out: Path, force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise ExperimentError(f"{out}: exists and is not a directory")
    if out.exists() and any(out.iterdir()) and not force:
        raise ExperimentError(f"{out}: directory is not empty (pass --force to write into it)")
    from possearch.experiment.runner import check_writable

    check_writable(out)


def check_waypoints(sc, steps: int, key: str) -> None:
    from possearch.config.validate import check_waypoints as check

    check(sc, steps, key)


def _painter(figures: bool, workers: int | None = None):
    """Forked processes that draw the figures (None without figures or matplotlib). By
    default two where the machine has a core for each beside this process, else one: on
    two cores a second painter loading matplotlib slows the mission's own start more than
    drawing two figures at once saves (a warm ``possearch run`` 1.10 -> 1.00 s)."""
    import importlib.util

    if not figures or importlib.util.find_spec("matplotlib") is None:
        return None
    from possearch.report.painter import Painter

    try:
        if workers is None:
            workers = min(2, max(1, (os.cpu_count() or 1) - 1))
        return Painter(workers)
    except (OSError, ValueError):  # no fork or no semaphores here: the figures are drawn inline
        return None


def _check_workers(a: argparse.Namespace, n_tasks: int) -> None:
    from possearch.experiment.executors import check_scheduler

    if a.scheduler:
        check_scheduler(a.scheduler)
    elif a.workers > 1:
        cores = os.cpu_count() or 1
        if a.workers > n_tasks:
            print(
                f"note: --workers {a.workers}: {n_tasks} tasks to run, so {n_tasks} worker "
                "processes",
                file=sys.stderr,
            )
        elif a.workers > cores:
            print(f"note: --workers {a.workers} on {cores} cores", file=sys.stderr)


def _execute(a: argparse.Namespace, call):
    """Run ``call(progress, on_failure)`` with a progress bar (unless --quiet or not a
    terminal) and one line per failed run; returns (outcome, wall seconds)."""
    bar = None
    interactive = sys.stderr.isatty() and not a.quiet
    t0 = time.perf_counter()

    def progress(done: int, total: int) -> None:
        nonlocal bar
        raise_pending()
        if not interactive:
            return
        if bar is None:
            from tqdm import tqdm

            bar = tqdm(total=total, unit="run", desc="missions", file=sys.stderr)
        bar.n = done
        bar.refresh()

    def on_failure(f) -> None:
        where = f" at point {f.point}" if f.point else ""
        print(
            f"error: run failed: method {f.method}, run {f.run}, seed {f.seed}{where}: {f.message}",
            file=sys.stderr,
        )

    try:
        outcome = call(progress, on_failure)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    raise_pending()
    return outcome, wall
