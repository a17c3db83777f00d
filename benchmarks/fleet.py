"""Cost of a decision step with 1, 2, 4 and 8 drones, side by side in one run (issue 14).

    python benchmarks/fleet.py [--steps 100] [--repeats 3]

A step of an N-drone fleet is N plans and N scans, so its cost should grow linearly in N;
the table gives the per-step time (median of missions on the paper preset, line formation,
kernels warm) and its ratio to the one-drone step, and the same per drone.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from possearch import fly, load_config  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    counts = (1, 2, 4, 8)
    print("| method | coordination | drones | step (ms) | ratio to 1 drone | per drone (ms) |")
    print("|---|---|---|---|---|---|")
    for method in ("possibilistic", "bayes-true"):
        for coordination in ("sequential", "independent"):
            base = None
            for n in counts:
                sets = [f"drone.count={n}", f'fleet.coordination="{coordination}"']
                sc = load_config("paper", sets=sets)
                fly(sc, method, 0, steps=3)  # warm
                times = []
                for seed in range(1, a.repeats + 1):
                    t = time.perf_counter()
                    fly(sc, method, seed, steps=a.steps, stop_epsilon=0.0)
                    times.append((time.perf_counter() - t) / a.steps)
                step = statistics.median(times) * 1e3
                base = base or step
                print(f"| {method} | {coordination} | {n} | {step:.3f} | {step / base:.2f} | "
                      f"{step / n:.3f} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
