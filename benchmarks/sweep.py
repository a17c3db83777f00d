"""The overhead of a sweep beyond its missions (issue 12), measured side by side.

    python benchmarks/sweep.py [--runs 20] [--workers 2]

Runs the same missions twice on the same executor: once bare (each task's mission, the
record built and dropped: what the missions cost), once as ``possearch sweep`` does it
(store, commits, bookkeeping), then writes the sweep's tables and figures. The overhead is
(sweep + report - bare) / (sweep + report). The sweep is the ``robustness`` grid's first
four points (2 band positions x 2 families at F = 0.005) with its five methods.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from possearch.experiment.executors import make_executor  # noqa: E402
from possearch.experiment.runner import safe_task  # noqa: E402
from possearch.experiment.sweep import plan_sweep, run_sweep  # noqa: E402
from possearch.records import Task  # noqa: E402
from possearch.report.sweep import write_sweep_outputs  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    grid = Path(tempfile.mkdtemp()) / "grid.toml"
    grid.write_text(
        'preset = "paper"\n'
        'methods = ["possibilistic", "bayes-true", "bayes-mid", "bayes-lo", "bayes-hi"]\n'
        "[set]\n"
        '"drone.start_jitter_m" = 5000.0\n"drone.start_jitter_deg" = 30.0\n'
        '"sensor.max_range_m" = 16000.0\n"sensor.false_alarm" = 0.005\n'
        "[axes]\n"
        '"sensor.band_position" = [0.0, 1.0]\n"sensor.band_family" = ["mixture", "parameters"]\n'
    )
    plan = plan_sweep(grid=grid, runs=a.runs)
    scenarios = tuple(p.scenario for p in plan.points)
    tasks = [
        Task(m, r, plan.seed, plan.steps, p)
        for r in range(plan.runs)
        for p in range(len(plan.points))
        for m in plan.methods
    ]
    # warm the kernels in this process (forked workers inherit them)
    for m in plan.methods:
        safe_task(scenarios, Task(m, 0, 0, 2, 0))
    ex = make_executor(a.workers, None)
    t = time.perf_counter()
    for _ in ex.map_unordered(safe_task, tasks, scenarios):
        pass
    bare = time.perf_counter() - t
    ex.close()
    out = Path(tempfile.mkdtemp()) / "sweep"
    t = time.perf_counter()
    run_sweep(plan, out, workers=a.workers)
    swept = time.perf_counter() - t
    t = time.perf_counter()
    write_sweep_outputs(out)
    report = time.perf_counter() - t
    shutil.rmtree(out.parent, ignore_errors=True)
    total = swept + report
    print(f"{len(plan.points)} points x {len(plan.methods)} methods x {plan.runs} runs = "
          f"{len(tasks)} missions of {plan.steps} steps, {a.workers} workers")  # fmt: skip
    print("| part | wall (s) | share of the sweep |")
    print("|---|---|---|")
    print(f"| missions alone (same executor, no store) | {bare:.2f} | {bare / total:.1%} |")
    print(f"| sweep (missions + store + bookkeeping) | {swept:.2f} | {swept / total:.1%} |")
    print(f"| report (tables, report.md, figures) | {report:.2f} | {report / total:.1%} |")
    print(f"| overhead beyond the missions | {total - bare:.2f} | {(total - bare) / total:.1%} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
