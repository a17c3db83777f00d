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

A belief without a compiled form (:meth:`~possearch.belief.base.GridBelief.compiled` is
None) gets the same UCT in NumPy (:func:`numpy_tree_search`), each node scored by the
belief's public ``reward_of_scans`` of its sequence: the deterministic sequence reward of
``lookahead-N`` (no sampled outcomes), so it is the best-first search described above for
every belief; it draws its rollouts from a NumPy stream seeded by the same per-decision draw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from possearch.planning._search import tree_search
from possearch.planning.base import (
    Plan,
    PlanView,
    end_poses,
    scan_rewards,
    sequence_reward,
    transit_plan,
    zone_args,
)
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
        ex, ey, eth, admissible = end_poses(view)
        if not admissible.any():
            return self.greedy.plan(view, rng)  # SPEC §5's fallback
        moving = transit_plan(view, ex, ey, admissible)
        if moving is not None:
            return moving
        single = scan_rewards(view, ex, ey, admissible) * b.n_active
        weights = sum(self.discount**j for j in range(self.depth))
        scale = float(np.max(single)) * weights
        if not scale > 0.0:
            scale = 1.0
        half, chord = view.actions.turn_constants(view.speed)
        c = b.compiled()
        if c is None:
            return self.numpy_plan(view, ex, ey, eth, admissible, scale, seed)
        choice, scans, nodes, visits, mean = tree_search(
            c.form, c.ta, c.tb, c.tt, c.state, g.form, c.max_range_m, c.altitude_m,
            view.x, view.y, view.theta, np.asarray(ex, dtype=np.float64),
            np.asarray(ey, dtype=np.float64), np.asarray(eth, dtype=np.float64),
            np.asarray(admissible, dtype=np.bool_), np.ascontiguousarray(half),
            np.ascontiguousarray(chord), g.width_m, g.height_m, self.depth, self.discount,
            self.iterations, self.exploration, scale, seed, *zone_args(view),
        )  # fmt: skip
        self.last = TreeStats(int(scans), int(nodes), visits, mean / b.n_active)
        if choice < 0:  # pragma: no cover - the root has an admissible child here
            return self.greedy.plan(view, rng)
        return Plan(int(choice), int(scans))

    def numpy_plan(self, view: PlanView, ex, ey, eth, admissible, scale: float, seed: int) -> Plan:
        """The tree on a NumPy-only belief (see the module's docstring)."""
        b = view.belief
        choice, scans, nodes, visits, mean = numpy_tree_search(
            view, ex, ey, eth, admissible, self.depth, self.discount, self.iterations,
            self.exploration, scale, np.random.default_rng(seed),
        )  # fmt: skip
        self.last = TreeStats(scans, nodes, visits, mean / b.n_active)
        if choice < 0:  # pragma: no cover - the root has an admissible child here
            return self.greedy.plan(view, np.random.default_rng(seed))
        return Plan(choice, scans)


def numpy_tree_search(view: PlanView, ex, ey, eth, admissible, depth: int, discount: float,
                      iterations: int, exploration: float, scale: float,
                      rng: np.random.Generator):  # fmt: skip
    """UCT as :func:`possearch.planning._search.tree_search` (expansion in action order, UCB1
    on ``Q / scale``, uniform rollouts over the actions that stay inside, most visits wins),
    a node's gain being the increase of ``reward_of_scans`` of its sequence (times
    n_active, like the compiled search's summed gains)."""
    b, g = view.belief, view.grid
    half, chord = view.actions.turn_constants(view.speed)
    n_act = half.shape[0]
    n_active = b.n_active
    disks: dict[tuple[float, float], tuple] = {}

    def disk(x: float, y: float):
        if (x, y) not in disks:
            disks[(x, y)] = g.disk(x, y, b.max_range_m, b.altitude_m)
        return disks[(x, y)]

    air = view.airspace

    def inside(x: float, y: float) -> bool:
        return 0.0 <= x <= g.width_m and 0.0 <= y <= g.height_m

    def admissible_from(x: float, y: float, th: float) -> NDArray[np.bool_]:
        """Later actions: the end pose inside S, the polyline clear of the zones."""
        ok = np.array(
            [
                inside(x + chord[c] * math.cos(th + half[c]), y + chord[c] * math.sin(th + half[c]))
                for c in range(n_act)
            ]
        )
        return ok if air is None else ok & air.clear(x, y, th)

    dur = np.asarray(view.actions.duration, dtype=np.float64)
    # node: [pose (x, y, th, time), children {action: node index}, tried, visits, value]
    poses = [(view.x, view.y, view.theta, view.clock)]
    children: list[dict[int, int]] = [{}]
    tried = [0]
    visits = [0]
    value = [0.0]
    scans = 0
    for _ in range(iterations):
        node, path = 0, [0]
        seq: list[tuple[float, float, float, float]] = []
        expanded = False
        while len(seq) < depth and not expanded:
            x, y, th, tt = poses[node]
            a = tried[node]
            allowed = admissible if node == 0 else admissible_from(x, y, th)
            while a < n_act and not allowed[a]:
                a += 1
            if a < n_act:
                tried[node] = a + 1
                if node == 0:
                    pose = (float(ex[a]), float(ey[a]), float(eth[a]), tt + float(dur[a]))
                else:
                    pose = (x + chord[a] * math.cos(th + half[a]),
                            y + chord[a] * math.sin(th + half[a]), th + 2.0 * half[a],
                            tt + float(dur[a]))  # fmt: skip
                poses.append(pose)
                children.append({})
                tried.append(0)
                visits.append(0)
                value.append(0.0)
                children[node][a] = len(poses) - 1
                node = len(poses) - 1
                expanded = True
            else:
                tried[node] = n_act
                log_n = math.log(max(visits[node], 1))
                best, top = -1, -math.inf
                for k in (children[node][c] for c in sorted(children[node])):
                    u = value[k] / visits[k] / scale + exploration * math.sqrt(log_n / visits[k])
                    if u > top:
                        top, best = u, k
                if best < 0:
                    break  # a dead end
                node = best
            path.append(node)
            seq.append(poses[node])
        in_tree = len(seq)
        if seq:
            x, y, th, tt = seq[-1]
            while len(seq) < depth:  # rollout
                ok = np.flatnonzero(admissible_from(x, y, th)).tolist()
                if not ok:
                    break
                c = ok[min(int(rng.random() * len(ok)), len(ok) - 1)]
                x, y = x + chord[c] * math.cos(th + half[c]), y + chord[c] * math.sin(th + half[c])
                th = th + 2.0 * half[c]
                tt = tt + float(dur[c])
                seq.append((x, y, th, tt))
        gains, before = [], 0.0
        for j in range(len(seq)):
            part = seq[: j + 1]
            scans_j = [disk(px, py) for px, py, _, _ in part]
            times_j = [t for _, _, _, t in part]
            poses_j = [(px, py) for px, py, _, _ in part]
            v = sequence_reward(b, scans_j, times_j, poses_j) * n_active
            gains.append(v - before)
            before = v
        scans += len(seq)
        ret = 0.0
        for j in range(len(seq) - 1, -1, -1):
            ret = gains[j] + discount * ret
            if j < in_tree:
                visits[path[j + 1]] += 1
                value[path[j + 1]] += ret
        visits[0] += 1
    root_visits = np.zeros(n_act, dtype=np.int64)
    root_mean = np.full(n_act, -math.inf)
    choice = -1
    for a, k in sorted(children[0].items()):
        if visits[k] == 0:
            continue
        root_visits[a], root_mean[a] = visits[k], value[k] / visits[k]
        if (
            choice < 0
            or root_visits[a] > root_visits[choice]
            or (root_visits[a] == root_visits[choice] and root_mean[a] > root_mean[choice])
        ):
            choice = a
    return choice, scans, len(poses), root_visits, root_mean
