"""Cost of one decision of each planner, relative to greedy, side by side (issue 11).

    python benchmarks/planners.py [--decisions 3]

Map states from a greedy bayes-true / possibilistic mission on the paper preset (after 20,
60, 100 steps); each planner decides from the same states. Reports the median decision time,
its ratio to greedy's, the nodes scored and, for lookahead, the share of sequences pruned.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from possearch import fly, load_config  # noqa: E402
from possearch.planning.base import PlanView  # noqa: E402
from possearch.planning.greedy import GreedyPlanner  # noqa: E402
from possearch.planning.lookahead import LookaheadPlanner  # noqa: E402


def states(sc, method: str, at=(20, 60, 100)):
    out = []

    def grab(k, belief, poses):
        if k in at:
            out.append((belief.copy(), poses[0].copy()))

    fly(sc, method, 0, 0, max(at), stop_epsilon=0.0, on_step=grab)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.parse_args()
    sc = load_config("paper")
    print("| belief | planner | decision (ms) | ratio to greedy | nodes | pruned |")
    print("|---|---|---|---|---|---|")
    for method in ("bayes-true", "possibilistic"):
        base = None
        for name, planner in (("greedy", GreedyPlanner()), ("lookahead-2", LookaheadPlanner(2)),
                              ("lookahead-3", LookaheadPlanner(3))):  # fmt: skip
            times, nodes, pruned, leaves = [], [], [], []
            for belief, pose in states(sc, method):
                poses = pose[None].copy()
                poses.setflags(write=False)
                view = PlanView(sc.grid, poses, 0, sc.drone.speed_mps, sc.drone.actions, belief,
                                sc.search.tie_tolerance)  # fmt: skip
                planner.plan(view, np.random.default_rng(0))  # warm
                t = time.perf_counter()
                plan = planner.plan(view, np.random.default_rng(0))
                times.append(time.perf_counter() - t)
                nodes.append(plan.evaluations)
                last = getattr(planner, "last", None)
                if last is not None and name != "greedy":
                    pruned.append(last.pruned)
                    leaves.append(last.leaves)
            ms = statistics.median(times) * 1e3
            base = base or ms
            share = f"{sum(pruned) / max(1, sum(pruned) + sum(leaves)):.0%}" if pruned else "-"
            print(f"| {method} | {name} | {ms:.2f} | {ms / base:.0f} | "
                  f"{statistics.median(nodes):.0f} | {share} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
