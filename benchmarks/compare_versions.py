"""Per-step time and report share of a base commit (default: 0.1) and HEAD, side by side.

    python benchmarks/compare_versions.py [--base 1a15fa2] [--repeats 5]

Checks out ``--base`` in a temporary git worktree and times, alternating base and HEAD in
fresh processes on the same machine in one run: the per-step time of a 220-step paper
mission per method (median over seeds 1..repeats, kernels warm), and the share of the
report (tables, CSVs, figures) in a full paper experiment (``possearch experiment --preset
paper --workers 2``, its report timed in the same process right after). The machines are
shared and noisy: read the ratios, which are measured side by side, not the seconds.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
METHODS = ["possibilistic", "bayes-true", "bayes-mid", "bayes-lo", "bayes-hi"]

PROBE = """
import json, sys, time
try:
    from possearch import fly, load_preset          # 0.2
except ImportError:
    from possearch.experiment import fly             # 0.1
    from possearch.presets import load_preset
sc = load_preset("paper")
out = {}
for m in %(methods)r:
    fly(sc, m, 0, 0, 5, stop_epsilon=0.0)            # load or compile the kernels
    times = []
    for seed in range(1, %(repeats)d + 1):
        t = time.perf_counter()
        fly(sc, m, seed, 0, 220, stop_epsilon=0.0)
        times.append((time.perf_counter() - t) / 220)
    out[m] = times
print(json.dumps(out))
"""

REPORT = """
import json, sys, time
from pathlib import Path
try:
    from possearch.report.tables import write_outputs   # 0.2
except ImportError:
    from possearch.report import write_outputs          # 0.1
t = time.perf_counter()
write_outputs(Path(sys.argv[1]), figures=True)
print(json.dumps(time.perf_counter() - t))
"""


def run(src: Path, args: list[str], code: str | None = None) -> str:
    env = dict(os.environ, PYTHONPATH=str(src))
    argv = [sys.executable, "-c", code, *args] if code else [sys.executable, "-m", *args]
    out = subprocess.run(argv, env=env, capture_output=True, text=True, cwd=src.parent)
    if out.returncode != 0:
        raise RuntimeError(f"{src}: {out.stderr.strip()[-500:]}")
    return out.stdout


def report_share(src: Path) -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp) / "exp"
        t = time.perf_counter()
        run(src, ["possearch", "experiment", "--preset", "paper", "--workers", "2",
                  "--out", str(d), "--quiet"])  # fmt: skip
        wall = time.perf_counter() - t
        rep = float(run(src, [str(d)], REPORT).strip().splitlines()[-1])
    return wall, rep


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="1a15fa2", help="the commit to compare with (0.1)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=2, help="alternations of base and HEAD")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        wt = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "-f", "--detach", str(wt), a.base],
                       cwd=ROOT, check=True, capture_output=True)  # fmt: skip
        try:
            trees = {"base": wt / "src", "head": ROOT / "src"}
            steps: dict[str, dict[str, list[float]]] = {k: {m: [] for m in METHODS} for k in trees}
            shares: dict[str, list[tuple[float, float]]] = {k: [] for k in trees}
            for _ in range(a.rounds):
                for name, src in trees.items():
                    got = json.loads(run(src, [], PROBE % {"methods": METHODS,
                                                          "repeats": a.repeats}))  # fmt: skip
                    for m in METHODS:
                        steps[name][m] += got[m]
                    shares[name].append(report_share(src))
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(wt)], cwd=ROOT,
                           capture_output=True)  # fmt: skip
    print(f"base {a.base} vs HEAD, {os.cpu_count()} cores; medians of "
          f"{a.rounds} x {a.repeats} missions, alternating\n")  # fmt: skip
    print("| method | base step (ms) | HEAD step (ms) | HEAD / base |")
    print("|---|---|---|---|")
    for m in METHODS:
        b = statistics.median(steps["base"][m]) * 1e3
        h = statistics.median(steps["head"][m]) * 1e3
        print(f"| {m} | {b:.3f} | {h:.3f} | {h / b:.3f} |")
    print()
    for name in trees:
        walls = [w for w, _ in shares[name]]
        reps = [r for _, r in shares[name]]
        w, r = statistics.median(walls), statistics.median(reps)
        print(
            f"{name}: paper experiment {w:.1f} s (incl. report), report {r:.2f} s "
            f"= {100 * r / w:.1f} % (runs: " + ", ".join(f"{x:.1f}" for x in walls) + ")"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
