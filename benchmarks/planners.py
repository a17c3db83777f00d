"""Cost of one decision of each planner, relative to greedy, side by side (issue 11).

    python benchmarks/planners.py

Map states from a greedy bayes-true / possibilistic mission on the paper preset (after 20,
60, 100, 160 steps); each planner decides from the same states. Reports the median decision
time, its ratio to greedy's, the median nodes (sequences' scans, or tree scans) scored and,
for lookahead, the share of the brute-force tree's leaves the bounds cut. The NumPy
reference of lookahead-2 is timed too (the compiled path's speed-up).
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
from possearch.planning.base import PlanView, end_poses  # noqa: E402
from possearch.planning.greedy import GreedyPlanner  # noqa: E402
from possearch.planning.lookahead import LookaheadPlanner  # noqa: E402
from possearch.planning.mcts import TreeSearchPlanner  # noqa: E402
from possearch.world.build import world  # noqa: E402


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
        planners = (
            ("greedy", GreedyPlanner()),
            ("lookahead-2 (NumPy)", LookaheadPlanner(2, compiled=False)),
            ("lookahead-2", LookaheadPlanner(2)),
            ("lookahead-3", LookaheadPlanner(3)),
            ("mcts 1000", TreeSearchPlanner(3, 1000)),
            ("mcts 10000", TreeSearchPlanner(3, 10000)),
        )
        grabbed = states(sc, method, at=(20, 60, 100, 160))
        for name, planner in planners:
            times, nodes, cut_leaves, all_leaves = [], [], 0, 0
            for belief, pose in grabbed:
                poses = pose[None].copy()
                poses.setflags(write=False)
                w = world(sc)
                view = PlanView(w.grid, poses, 0, sc.drone.speed_mps, w.actions, belief,
                                sc.search.tie_tolerance)  # fmt: skip
                planner.plan(view, np.random.default_rng(0))  # warm
                t = time.perf_counter()
                plan = planner.plan(view, np.random.default_rng(0))
                times.append(time.perf_counter() - t)
                nodes.append(plan.evaluations)
                if isinstance(planner, LookaheadPlanner) and planner.compiled:
                    kept = planner.last.leaves
                    full = LookaheadPlanner(planner.depth)
                    full.compiled_best(view, *end_poses(view), prune=False)
                    cut_leaves += full.last.leaves - kept
                    all_leaves += full.last.leaves
            ms = statistics.median(times) * 1e3
            base = base or ms
            share = f"{cut_leaves / all_leaves:.1%}" if all_leaves else "-"
            print(f"| {method} | {name} | {ms:.2f} | {ms / base:.1f} | "
                  f"{statistics.median(nodes):.0f} | {share} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
