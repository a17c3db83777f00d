"""The paper experiment's wall time against its missions alone (issue 26).

    python benchmarks/experiment_wall.py [--rounds 2] [--workers 2]

Side by side in one run, alternated ``--rounds`` times:

* **missions alone**: the experiment's 300 missions (100 runs x possibilistic, bayes-true,
  bayes-mid, 220 steps) flown one after another in this process, kernels warm, nothing
  stored; divided by the workers, the wall an experiment could reach if everything else
  were free;
* **experiment**: ``possearch experiment --preset paper --workers N --out DIR --quiet`` in a
  fresh directory (a new process: imports, warm-up, the pool, every run committed to
  SQLite, tables, report and figures), with its phases from the command's own clock: the
  runs (``... computed, ... s``) and what follows them (tables, report, figures).

Prints the ratio experiment / (missions / workers), the issue's goal being 1.2, and the
medians. The machine is shared: compare the ratio of one run, not absolute times.
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from possearch import fly, load_config  # noqa: E402

METHODS = ("possibilistic", "bayes-true", "bayes-mid")


def missions_alone(runs: int, steps: int) -> float:
    sc = load_config("paper")
    for m in METHODS:
        fly(sc, m, 0, 0, steps=2)  # warm
    t = time.perf_counter()
    for r in range(runs):
        for m in METHODS:
            fly(sc, m, 0, r, steps=steps, stop_epsilon=0.0)
    return time.perf_counter() - t


def experiment(workers: int, runs: int) -> tuple[float, float]:
    """(wall of the command, seconds of its runs phase)."""
    out = Path(tempfile.mkdtemp(prefix="possearch-wall-"))
    cmd = [sys.executable, "-m", "possearch", "experiment", "--preset", "paper", "--workers",
           str(workers), "--runs", str(runs), "--out", str(out / "o"), "--quiet"]  # fmt: skip
    try:
        t = time.perf_counter()
        done = subprocess.run(cmd, capture_output=True, text=True, check=True)
        wall = time.perf_counter() - t
    finally:
        shutil.rmtree(out, ignore_errors=True)
    found = re.search(r"failed, ([0-9.]+) s;", done.stdout)
    return wall, float(found.group(1)) if found else float("nan")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--runs", type=int, default=100)
    a = ap.parse_args()
    alone, walls, phases = [], [], []
    for _ in range(a.rounds):
        alone.append(missions_alone(a.runs, 220))
        w, p = experiment(a.workers, a.runs)
        walls.append(w)
        phases.append(p)
    t, w, p = (statistics.median(v) for v in (alone, walls, phases))
    ideal = t / a.workers
    print(f"python benchmarks/experiment_wall.py --rounds {a.rounds} --workers {a.workers}")
    print("| what | seconds |")
    print("|---|---|")
    print(f"| {3 * a.runs} missions alone, one process | {t:.2f} |")
    print(f"| ... divided by {a.workers} workers | {ideal:.2f} |")
    print(f"| `possearch experiment` wall | {w:.2f} |")
    print(f"| ... of which its runs (own clock) | {p:.2f} |")
    print(f"| ... start-up before and outputs after the runs | {w - p:.2f} |")
    print(f"\nratio experiment / (missions / workers): {w / ideal:.2f} (goal 1.2)")
    print("rounds:", ", ".join(f"{x:.1f}/{y:.1f}" for x, y in zip(alone, walls, strict=True)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
