"""Cost of a decision step of the robust possibilistic maps, side by side (issue 13).

    python benchmarks/profile.py [--steps 150] [--repeats 3]

Per-step time (median over missions on the paper preset, kernels warm) of possibilistic,
possibilistic-profile (21 band positions, each family, each reward) and
possibilistic-shared, and the ratio to the paper's possibilistic step; then -shared's
step against the size of the area (its coupling is recomputed over every cell).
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
from possearch.world.build import world  # noqa: E402


def step_ms(sc, method: str, steps: int, repeats: int) -> float:
    fly(sc, method, 0, steps=3)  # warm
    times = []
    for seed in range(1, repeats + 1):
        t = time.perf_counter()
        fly(sc, method, seed, steps=steps, stop_epsilon=0.0)
        times.append((time.perf_counter() - t) / steps)
    return statistics.median(times) * 1e3


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    cases = [
        ("possibilistic", []),
        ("possibilistic", ['search.poss_reward="checking"']),
        ("possibilistic-profile", []),
        ("possibilistic-profile", ['search.profile_family="parameters"']),
        ("possibilistic-profile", ['search.poss_reward="checking"']),
        ("possibilistic-shared", []),
    ]
    print("| method | settings | step (ms) | ratio to possibilistic |")
    print("|---|---|---|---|")
    base = None
    for method, sets in cases:
        ms = step_ms(load_config("paper", sets=sets), method, a.steps, a.repeats)
        base = base or ms
        print(f"| {method} | {' '.join(sets) or 'defaults'} | {ms:.3f} | {ms / base:.2f} |")
    print("\n| area (cells) | possibilistic-profile (ms) | possibilistic-shared (ms) |")
    print("|---|---|---|")
    for side in (50_000.0, 100_000.0, 200_000.0):
        sets = [f"area.width_m={side}", f"area.height_m={side * 0.9}",
                f"drone.start_x_m={side / 2}"]  # fmt: skip
        sc = load_config("paper", sets=sets)
        p = step_ms(sc, "possibilistic-profile", a.steps, a.repeats)
        s = step_ms(sc, "possibilistic-shared", a.steps, a.repeats)
        print(f"| {world(sc).grid.n_cells} | {p:.3f} | {s:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
