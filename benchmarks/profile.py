"""Cost of a decision step of the robust possibilistic maps, side by side (issue 13).

    python benchmarks/profile.py [--steps 150] [--repeats 5]

Per-step time (median over missions on the paper preset, kernels warm, the cases alternated
in each round) of possibilistic, possibilistic-profile (21 band positions, each family, each
reward) and possibilistic-shared, and the ratio to the paper's possibilistic step; then the
three against the size of the area (-shared's coupling is recomputed after each scan over
the cells seen so far, issue 26).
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


def one_step_ms(sc, method: str, seed: int, steps: int) -> float:
    t = time.perf_counter()
    fly(sc, method, seed, steps=steps, stop_epsilon=0.0)
    return (time.perf_counter() - t) / steps * 1e3


def side_by_side(cases, steps: int, repeats: int) -> list[float]:
    """Median per-step ms of each ``(scenario, method)``, the cases alternated within each
    round (seed = round) so that a noisy minute weighs on all of them alike."""
    for sc, method in cases:
        fly(sc, method, 0, steps=3)  # warm
    times: list[list[float]] = [[] for _ in cases]
    for seed in range(1, repeats + 1):
        for i, (sc, method) in enumerate(cases):
            times[i].append(one_step_ms(sc, method, seed, steps))
    return [statistics.median(t) for t in times]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    cases = [
        ("possibilistic", []),
        ("possibilistic", ['search.poss_reward="checking"']),
        ("possibilistic-profile", []),
        ("possibilistic-profile", ['search.profile_family="parameters"']),
        ("possibilistic-profile", ['search.poss_reward="checking"']),
        ("possibilistic-shared", []),
    ]
    ms = side_by_side([(load_config("paper", sets=s), m) for m, s in cases], a.steps, a.repeats)
    print(f"python benchmarks/profile.py --steps {a.steps} --repeats {a.repeats}")
    print("(median over missions, cases alternated; goals: -profile <= 2x, -shared <= 4x)\n")
    print("| method | settings | step (ms) | ratio to possibilistic |")
    print("|---|---|---|---|")
    for (method, sets), t in zip(cases, ms, strict=True):
        print(f"| {method} | {' '.join(sets) or 'defaults'} | {t:.3f} | {t / ms[0]:.2f} |")
    print(
        "\n| area (cells) | possibilistic (ms) | -profile (ms) | -shared (ms) | -shared / poss. |"
    )
    print("|---|---|---|---|---|")
    for side in (50_000.0, 100_000.0, 200_000.0):
        sets = [f"area.width_m={side}", f"area.height_m={side * 0.9}",
                f"drone.start_x_m={side / 2}"]  # fmt: skip
        sc = load_config("paper", sets=sets)
        methods = ("possibilistic", "possibilistic-profile", "possibilistic-shared")
        p, q, r = side_by_side([(sc, m) for m in methods], a.steps, a.repeats)
        print(f"| {world(sc).grid.n_cells} | {p:.3f} | {q:.3f} | {r:.3f} | {r / p:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
