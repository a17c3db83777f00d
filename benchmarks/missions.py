"""Issue 2's figures: one 220-step paper mission per method through the CLI.

``python benchmarks/missions.py`` runs ``possearch run --preset paper --method M --seed S``
for seeds 1-5 and each method, and prints the median wall time of the whole command (Python
start-up and figures included) and of the mission alone, with the final OSPA, true and false
positives of each seed.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
METHODS = ["possibilistic", "bayes-true", "bayes-mid", "bayes-lo", "bayes-hi"]


def main() -> int:
    seeds = [1, 2, 3, 4, 5]
    print(
        "| method | median wall of `possearch run` (s) | median mission (s) | "
        "final OSPA km / TP / FP, seeds 1-5 |"
    )
    print("|---|---|---|---|")
    for m in METHODS:
        walls, missions, finals = [], [], []
        for seed in seeds:
            with tempfile.TemporaryDirectory() as tmp:
                out = Path(tmp) / "run"
                t = time.perf_counter()
                r = subprocess.run(
                    [
                        sys.executable,
                        "-m",
                        "possearch",
                        "run",
                        "--preset",
                        "paper",
                        "--method",
                        m,
                        "--seed",
                        str(seed),
                        "--out",
                        str(out),
                    ],
                    cwd=ROOT,
                    capture_output=True,
                    text=True,
                    check=True,
                )
                walls.append(time.perf_counter() - t)
                missions.append(float(r.stdout.split(" steps in ")[1].split(" s;")[0]))
                f = json.loads((out / "summary.json").read_text())["final"]
                finals.append(
                    f"{f['ospa_m'] / 1e3:.1f}/{f['true_positives']}/{f['false_positives']}"
                )
        print(
            f"| {m} | {statistics.median(walls):.2f} | {statistics.median(missions):.3f} | "
            f"{', '.join(finals)} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
