"""The lookahead rule by scoring every sequence: the oracle of the pruned searches."""

from __future__ import annotations

import numpy as np

from possearch.planning.base import PlanView, end_poses, pick
from possearch.planning.lookahead import LookaheadPlanner


def brute_force(view: PlanView, depth: int, discount: float = 1.0) -> int:
    """The rule of SPEC §10.7 by scoring every sequence, no pruning (the NumPy search)."""
    planner = LookaheadPlanner(depth, discount)
    if depth == 1:
        return planner.plan(view, np.random.default_rng(0)).action
    ex, ey, eth, admissible = end_poses(view)
    scores = planner.scores(view, ex, ey, eth, admissible, prune=False) if admissible.any() else []
    if not scores:
        return pick(view, np.zeros(len(view.actions)), ex, ey, admissible)
    return LookaheadPlanner.choose(scores, view.tie_tolerance)
