"""Exhaustive N-step lookahead with branch and bound (SPEC §10.7).

Every admissible sequence of N actions (every end pose inside S; the first action also
meets the planner's admissibility rule and the fleet's separation) is scored by the
belief's reward of its scans applied in order, ``sum_j gamma^(j-1) R_j``, where ``R_j`` is
what the j-th scan adds to :meth:`~possearch.belief.base.GridBelief.reward_of_scans` of the
first j scans: for Bayes the exact expected entropy decrease of the joint scans (a cell seen
s times has 2^s outcomes), for the possibilistic maps the hypothesised measurement applied
scan by scan. The first action of the best sequence is flown (receding horizon); ties as
SPEC §5, in lexicographic order of the sequences. ``lookahead-1`` is ``greedy``.

Pruning (discount 1 only): a node's score plus the most its remaining scans can add. For
Bayes (exact reward) the joint expected entropy decrease is submodular in the scans, so a
remaining scan adds at most its single-scan reward on the current map, and the bound is the
sum over the remaining levels of the best single-scan reward of any pose reachable there
(compiled rewards). For the possibilistic maps (no such property for the hypothesis chain)
no scan can lower a cell's uncertainty below 0, so the remaining gain is at most the summed
uncertainty of the cells the remaining scans can reach: the current uncertainty, or 1 for a
cell the prefix has scanned (a hypothesised update may raise it); the cells lie in a box of
half-side (remaining actions x longest chord + range) around the node's pose, summed in O(1)
from an integral image (a loose bound: it rarely cuts). A subtree is cut only when
that bound is below the best score so far less the tie band, so the optimum and every
sequence tied with it survive (tests compare with brute force).

Production runs :func:`possearch.planning._search.sequence_scores` (compiled, depth first,
the state advanced and restored in place; first actions explored best single scan first, so
a good incumbent cuts early) for every belief that offers a compiled form
(:meth:`~possearch.belief.base.GridBelief.compiled`); this module's NumPy search
(:meth:`LookaheadPlanner.scores`, on the belief's public ``reward_of_scans``) serves a
belief without one and is the compiled search's reference. Which bound may cut comes from
the belief's declared :class:`~possearch.belief.base.Capabilities`. The compiled Bayes bound
is tighter than the NumPy one: each remaining level adds at most what one scan from
anywhere within reach could bring on the map before the sequence, every cell at the least
range it could be seen from (submodularity, and Blackwell's garbling for a detection
probability that does not rise with range: the ``range_bound`` capability).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from possearch.belief.base import Capabilities
from possearch.planning._search import sequence_scores
from possearch.planning.base import (
    Plan,
    PlanView,
    end_poses,
    sequence_reward,
    transit_plan,
    zone_args,
)
from possearch.planning.greedy import GreedyPlanner


@dataclass
class Search:
    """One decision's search state (counts for the records and the benchmark)."""

    best: float = -math.inf
    nodes: int = 0
    leaves: int = 0
    pruned: int = 0


class LookaheadPlanner:
    def __init__(self, depth: int, discount: float = 1.0, compiled: bool = True) -> None:
        if not 1 <= depth <= 5:
            raise ValueError("lookahead depth must be 1..5")
        self.depth = int(depth)
        self.discount = float(discount)
        self.compiled = compiled
        self.greedy = GreedyPlanner()
        self.last = Search()

    def plan(self, view: PlanView, rng: np.random.Generator) -> Plan:
        if self.depth == 1:
            return self.greedy.plan(view, rng)
        ex, ey, eth, admissible = end_poses(view)
        if not admissible.any():
            return self.greedy.plan(view, rng)  # SPEC §5's fallback
        moving = transit_plan(view, ex, ey, admissible)
        if moving is not None:
            return moving
        if self.compiled and view.belief.capabilities().compiled:
            action = self.compiled_choice(view, ex, ey, eth, admissible)
            if action < 0:
                return self.greedy.plan(view, rng)  # no admissible sequence of N actions
            return Plan(action, self.last.nodes)
        scores = self.scores(view, ex, ey, eth, admissible)
        if not scores:
            return self.greedy.plan(view, rng)  # no admissible sequence of N actions
        return Plan(self.choose(scores, view.tie_tolerance), self.last.nodes)

    def compiled_choice(self, view: PlanView, ex, ey, eth, admissible, prune: bool = True) -> int:
        """The compiled search: the first action of the best sequence, -1 if none."""
        best = self.compiled_best(view, ex, ey, eth, admissible, prune)
        if not np.isfinite(best).any():
            return -1
        top = float(np.max(best))
        tol = view.tie_tolerance
        return int(np.argmax(best >= top - tol * abs(top)))  # first in lexicographic order

    def compiled_best(self, view: PlanView, ex, ey, eth, admissible, prune: bool = True):
        """Best score (reward units) of the sequences under each first action; -inf where
        none survives or none is admissible."""
        b, g = view.belief, view.grid
        c = b.compiled()
        assert c is not None
        half, chord = view.actions.turn_constants(view.speed)
        single = b.rewards_at(ex, ey, admissible)
        ok = np.flatnonzero(admissible)
        order = ok[np.argsort(-single[ok], kind="stable")].astype(np.int64)
        mode = prune_mode(b.capabilities(), self.discount) if prune else 0
        u = np.zeros(0)
        integral = np.zeros((1, 1))
        if mode == 2:
            u = b.uncertainty_map()
            integral = np.zeros((g.ny + 1, g.nx + 1))
            integral[1:, 1:] = u.reshape(g.ny, g.nx).cumsum(0).cumsum(1)
        best, nodes, leaves, cut = sequence_scores(
            c.form, c.ta, c.tb, c.tt, c.state, g.form, c.max_range_m, c.altitude_m,
            np.asarray(ex, dtype=np.float64), np.asarray(ey, dtype=np.float64),
            np.asarray(eth, dtype=np.float64), order, np.ascontiguousarray(half),
            np.ascontiguousarray(chord), g.width_m, g.height_m, self.depth, self.discount,
            mode, view.tie_tolerance, u, integral, *zone_args(view),
        )  # fmt: skip
        self.last = Search(float(np.max(best)) / b.n_active, int(nodes), int(leaves), int(cut))
        return best / b.n_active

    @staticmethod
    def choose(scores: list[tuple[tuple[int, ...], float]], tol: float) -> int:
        """The first action of the best sequence; ties within ``tol * |best|``, first in
        lexicographic order (``scores`` are in that order)."""
        best = max(s for _, s in scores)
        for seq, s in scores:
            if s >= best - tol * abs(best):
                return seq[0]
        return scores[0][0][0]  # pragma: no cover - the best is always in the list

    def scores(
        self, view: PlanView, ex, ey, eth, admissible, prune: bool = True
    ) -> list[tuple[tuple[int, ...], float]]:
        """Every surviving full sequence with its score, in lexicographic order."""
        b, g = view.belief, view.grid
        actions, speed = view.actions, view.speed
        half, chord = actions.turn_constants(speed)
        disk_of: dict[tuple[float, float], tuple[NDArray[np.int64], NDArray[np.float64]]] = {}

        def disk(x: float, y: float):
            key = (x, y)
            if key not in disk_of:
                disk_of[key] = g.disk(x, y, b.max_range_m, b.altitude_m)
            return disk_of[key]

        caps = b.capabilities()
        # the bound holds for rewards that are decreases of the uncertainty (not "checking")
        prune = prune and self.discount == 1.0 and caps.uncertainty_bound
        u = b.uncertainty_map().reshape(g.ny, g.nx)
        integral = np.zeros((g.ny + 1, g.nx + 1))
        integral[1:, 1:] = u.cumsum(0).cumsum(1)
        # Bayes' exact expectation never raises a cell's expected entropy; a hypothesised
        # update may raise a cell's uncertainty, up to 1
        raised = caps.reward != "exact"
        step = float(np.max(chord)) if chord.size else 0.0
        search = Search()
        self.last = search
        out: list[tuple[tuple[int, ...], float]] = []
        n_active = b.n_active
        tol = view.tie_tolerance

        def bound(x: float, y: float, remaining: int, union: NDArray[np.int64]) -> float:
            reach = remaining * step + b.max_range_m + g.cell_m
            i0 = max(0, int(math.floor((x - reach) / g.cell_m)))
            i1 = min(g.nx, int(math.ceil((x + reach) / g.cell_m)))
            j0 = max(0, int(math.floor((y - reach) / g.cell_m)))
            j1 = min(g.ny, int(math.ceil((y + reach) / g.cell_m)))
            if i1 <= i0 or j1 <= j0:
                return 0.0
            total = integral[j1, i1] - integral[j0, i1] - integral[j1, i0] + integral[j0, i0]
            if raised and union.size:
                cx, cy = union % g.nx, union // g.nx
                inside = (cx >= i0) & (cx < i1) & (cy >= j0) & (cy < j1)
                flat = u.reshape(-1)[union[inside]]
                total += float(np.sum(1.0 - flat))
            return total / n_active

        submodular = caps.submodular

        def level_maxima(x: float, y: float, th: float, remaining: int) -> float:
            """Bayes: the sum over the remaining levels of the best single-scan reward of
            any pose reachable at that level, on the current map. The joint expected
            entropy decrease is submodular in the scans (they are independent given each
            cell's state), so what a scan adds after others is at most what it brings
            alone."""
            xs, ys, ts = np.array([x]), np.array([y]), np.array([th])
            total = 0.0
            for _ in range(remaining):
                xs = (xs[:, None] + chord * np.cos(ts[:, None] + half)).ravel()
                ys = (ys[:, None] + chord * np.sin(ts[:, None] + half)).ravel()
                ts = (ts[:, None] + 2.0 * half).ravel()
                ok = (xs >= 0) & (xs <= g.width_m) & (ys >= 0) & (ys <= g.height_m)
                xs, ys, ts = xs[ok], ys[ok], ts[ok]
                if xs.size == 0:
                    return 0.0
                total += float(np.max(b.rewards_at(xs, ys, np.ones(xs.size, dtype=bool))))
            return total * (1.0 + 1e-9) + 1e-15  # compiled and NumPy sums differ in rounding

        dur = np.asarray(actions.duration, dtype=np.float64)

        def visit(seq, scans, times, where, x, y, th, value, score):
            j = len(seq)
            if j == self.depth:
                search.leaves += 1
                out.append((tuple(seq), score))
                search.best = max(search.best, score)
                return
            nx_ = x + chord * np.cos(th + half)
            ny_ = y + chord * np.sin(th + half)
            nth = th + 2.0 * half
            ok = (nx_ >= 0) & (nx_ <= g.width_m) & (ny_ >= 0) & (ny_ <= g.height_m)
            if view.airspace is not None:
                ok &= view.airspace.clear(x, y, th)
            for a in range(len(actions)):
                if not ok[a]:
                    continue
                px, py = float(nx_[a]), float(ny_[a])
                new_scans = [*scans, disk(px, py)]
                new_times = [*times, times[-1] + float(dur[a])]
                new_where = [*where, (px, py)]
                v = sequence_reward(b, new_scans, new_times, new_where)
                search.nodes += 1
                s = score + self.discount**j * (v - value)
                if prune and j + 1 < self.depth and search.best > -math.inf:
                    remaining = self.depth - j - 1
                    if submodular:
                        ub = s + level_maxima(px, py, float(nth[a]), remaining)
                    else:
                        union = np.unique(np.concatenate([c for c, _ in new_scans]))
                        ub = s + bound(px, py, remaining, union)
                    if ub < search.best - tol * abs(search.best):
                        search.pruned += 1
                        continue
                visit([*seq, a], new_scans, new_times, new_where, px, py, float(nth[a]), v, s)

        for a in range(len(actions)):
            if not admissible[a]:
                continue
            px, py = float(ex[a]), float(ey[a])
            scans = [disk(px, py)]
            times = [view.clock + float(dur[a])]
            v = sequence_reward(b, scans, times, [(px, py)])
            search.nodes += 1
            visit([a], scans, times, [(px, py)], px, py, float(eth[a]), v, v)
        return out


def prune_mode(caps: Capabilities, discount: float) -> int:
    """Which bound the compiled search may cut with: 1 the exact Bayes bound (a submodular
    reward whose gains fall with range), 2 the box bound (rewards that are decreases of an
    uncertainty in [0, 1], discount at most 1), 0 none."""
    if discount > 1.0:
        return 0
    if caps.submodular:
        return 1 if caps.range_bound else 0
    return 2 if caps.uncertainty_bound else 0
