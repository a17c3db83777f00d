"""``possearch sweep``: experiments over a grid of config values, in one database."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from possearch.cli._common import _check_workers, _execute
from possearch.cli._options import _add_execution, _add_scenario, _runs, _seed, _steps


def add_parser_sweep(sub: Any) -> None:
    """The arguments of ``possearch sweep``."""
    sw = sub.add_parser(
        "sweep",
        help="experiments over a grid of config values, in one database",
        description="Run every combination of the listed values (--set KEY=V1,V2,... or "
        "--grid FILE.toml, or a built-in sweep such as --preset robustness) with paired runs "
        "(run i has the same targets at every point), commit each run to DIR/runs.sqlite, "
        "then write sweep.csv, regret.csv, report.md and figures.",
    )
    _add_scenario(sw, sweep=True)
    sw.add_argument(
        "--grid",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="sweep definition: [axes], optional [zip.NAME], [set], preset/config, methods, "
        "runs (see the README)",
    )
    sw.add_argument(
        "--methods",
        default=None,
        help="comma-separated methods (default: the grid's, else possibilistic,bayes-true,"
        "bayes-mid)",
    )
    sw.add_argument(
        "--runs", type=_runs, default=None, help="runs per point and method (default: 100)"
    )
    sw.add_argument(
        "--steps",
        type=_steps,
        default=None,
        help="steps per run (default: search.max_steps)",
    )
    sw.add_argument("--seed", type=_seed, default=None, help="sweep seed (default: 0)")
    _add_execution(sw)


def cmd_sweep(a: argparse.Namespace) -> int:
    from possearch.experiment.sweep import plan_sweep, run_sweep
    from possearch.report.sweep import write_sweep_outputs

    plan = plan_sweep(a.preset, a.config, a.grid, a.sets, a.methods, a.runs, a.steps, a.seed)
    for text in dict.fromkeys(plan.warnings):  # each once, in order
        print(f"warning: {text}", file=sys.stderr)
    _check_workers(a, plan.n_missions)
    if not a.quiet:
        print(
            f"sweep: {len(plan.points)} points x {len(plan.methods)} methods x {plan.runs} "
            f"runs = {plan.n_missions} missions of {plan.steps} steps",
            file=sys.stderr,
        )

    def call(progress, on_failure):
        return run_sweep(plan, a.out, a.workers, a.resume, a.scheduler, progress, on_failure)

    outcome, wall = _execute(a, call)
    t0 = time.perf_counter()
    written = write_sweep_outputs(a.out, figures=not a.no_figures, checked=True)
    print(
        f"sweep: {len(plan.points)} points, {outcome.computed} runs computed, "
        f"{outcome.skipped} resumed, {len(outcome.failures)} failed, {wall:.1f} s "
        f"(report {time.perf_counter() - t0:.1f} s); wrote {', '.join(written)} to {a.out}"
    )
    return 1 if outcome.failures else 0
