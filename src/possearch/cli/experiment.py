"""``possearch experiment``: a Monte Carlo comparison of methods."""

from __future__ import annotations

import argparse
from typing import Any

from possearch.cli._common import _check_workers, _execute, _painter, load_scenario
from possearch.cli._options import _add_execution, _add_scenario, _runs, _seed, _steps


def add_parser_experiment(sub: Any) -> None:
    """The arguments of ``possearch experiment``."""
    e = sub.add_parser(
        "experiment",
        help="Monte Carlo comparison of methods",
        description="Run N paired runs of each method (same targets per run), "
        "commit each to DIR/runs.sqlite, then write tables, figures and "
        "report.md.",
    )
    _add_scenario(e)
    e.add_argument(
        "--methods",
        default="possibilistic,bayes-true,bayes-mid",
        help="comma-separated methods BELIEF[:PLANNER] (default: %(default)s)",
    )
    e.add_argument(
        "--runs",
        type=_runs,
        default=100,
        help="Monte Carlo runs per method (default: %(default)s)",
    )
    e.add_argument(
        "--steps",
        type=_steps,
        default=None,
        help="steps per run (default: search.max_steps, 220 for the paper)",
    )
    e.add_argument("--seed", type=_seed, default=0, help="experiment seed (default: %(default)s)")
    _add_execution(e)


def cmd_experiment(a: argparse.Namespace) -> int:
    from possearch.experiment.runner import run_experiment
    from possearch.methods import check_fits, parse_methods
    from possearch.report.tables import write_outputs

    sc = load_scenario(a.preset, a.config, a.sets)
    methods = parse_methods(a.methods)
    for m in methods:
        check_fits(sc, m)
    _check_workers(a, a.runs * len(methods))  # at most; a resume has fewer
    steps = a.steps or sc.search.max_steps

    def call(progress, on_failure):
        return run_experiment(sc, a.out, methods, a.runs, steps, a.seed, a.workers, a.resume,
                              a.scheduler, progress, on_failure)  # fmt: skip

    # one process loads matplotlib while this one starts the runs (a core is idle then)
    painter = _painter(not a.no_figures, workers=1)
    try:
        outcome, wall = _execute(a, call)
        # every run in the store was committed by this process or checked when it resumed
        written = write_outputs(a.out, figures=not a.no_figures, checked=True, painter=painter)
    finally:
        if painter is not None:
            painter.close()
    print(
        f"experiment {sc.name}: {outcome.computed} runs computed, {outcome.skipped} "
        f"resumed, {len(outcome.failures)} failed, {wall:.1f} s; wrote "
        f"{', '.join(written)} to {a.out}"
    )
    return 1 if outcome.failures else 0
