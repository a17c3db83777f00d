"""Monte Carlo tree search (UCT) with an iteration budget (SPEC §10.7).

The tree holds sequences of up to ``depth`` actions from the drone's pose; each iteration
descends by UCB1 (Kocsis and Szepesvári's UCT), expands one node, rolls out uniform random
actions to the depth and backs up the discounted return ``sum_j gamma^j R_j``. A scan's
``R_j`` is the belief's single-scan reward on the state the scans before it left:

- **Bayes** (exact reward): each scan of the descent draws an outcome for every cell it
  sees from the predictive report probability ``q = D P + F (1 - P)`` and the posterior
  advances by it; by the chain rule of mutual information the summed expected gains are an
  unbiased estimate of the sequence's joint reward, the number ``lookahead-N`` computes
  exactly. The tree is a stochastic search that converges to the lookahead optimum.
- **Possibilistic** (and Bayes with the one-outcome reward): the hypothesis rule is
  deterministic, so every visit of a node sees the same state and the same reward. The
  randomness left is the rollout's; the tree is a best-first search over the deterministic
  sequence tree of ``lookahead-N``, with UCB deciding which branch to deepen, and with a
  budget of at least the tree's size (and exploration > 0) it has scored every sequence.

Rewards are put on one scale before UCB: ``Q`` is divided by the best single-scan reward at
the root times ``sum_j gamma^j`` (so a return is about 1 and ``planner.exploration`` has its
textbook meaning, default ``1/sqrt(2)``). The action flown is the root child of most
visits (ties: larger mean, then the first). Everything random comes from a splitmix64
stream seeded by one draw from the planner's stream per decision: the same seed flies the
same path. The budget is a count (``planner.iterations``), never seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from possearch.belief._kernels import BayesForm, PossForm, ProfileForm, tree_search
from possearch.planning.base import Plan, PlanView, end_poses
from possearch.planning.greedy import GreedyPlanner


@dataclass
class TreeStats:
    """One decision's search (for the benchmark and tests)."""

    scans: int = 0
    nodes: int = 0
    visits: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    mean: np.ndarray = field(default_factory=lambda: np.zeros(0))


class TreeSearchPlanner:
    def __init__(
        self,
        depth: int = 3,
        iterations: int = 1000,
        exploration: float = 1.0 / math.sqrt(2.0),
        discount: float = 1.0,
    ) -> None:
        if depth < 1 or iterations < 1 or exploration < 0.0 or not 0.0 < discount <= 1.0:
            raise ValueError(
                "mcts needs depth >= 1, iterations >= 1, exploration >= 0, 0 < discount <= 1"
            )
        self.depth = int(depth)
        self.iterations = int(iterations)
        self.exploration = float(exploration)
        self.discount = float(discount)
        self.greedy = GreedyPlanner()
        self.last = TreeStats()

    def plan(self, view: PlanView, rng: np.random.Generator) -> Plan:
        seed = int(rng.integers(0, 2**63 - 1))  # drawn every decision: the stream advances
        b, g = view.belief, view.grid
        form, ta, tb, tt = b.form
        if not isinstance(form, (BayesForm, PossForm, ProfileForm)):
            raise TypeError(f"mcts needs a built-in belief, not {type(b).__name__}")
        ex, ey, eth, admissible = end_poses(view)
        if not admissible.any():
            return self.greedy.plan(view, rng)  # SPEC §5's fallback
        single = b.rewards_at(ex, ey, admissible) * b.n_active
        weights = sum(self.discount**j for j in range(self.depth))
        scale = float(np.max(single)) * weights
        if not scale > 0.0:
            scale = 1.0
        half, chord = view.actions.turn_constants(view.speed)
        choice, scans, nodes, visits, mean = tree_search(
            form, ta, tb, tt, b.state.copy(), g.form, b.max_range_m, b.altitude_m,
            view.x, view.y, view.theta, np.asarray(ex, dtype=np.float64),
            np.asarray(ey, dtype=np.float64), np.asarray(eth, dtype=np.float64),
            np.asarray(admissible, dtype=np.bool_), np.ascontiguousarray(half),
            np.ascontiguousarray(chord), g.width_m, g.height_m, self.depth, self.discount,
            self.iterations, self.exploration, scale, seed,
        )  # fmt: skip
        self.last = TreeStats(int(scans), int(nodes), visits, mean / b.n_active)
        if choice < 0:  # pragma: no cover - the root has an admissible child here
            return self.greedy.plan(view, rng)
        return Plan(int(choice), int(scans))
