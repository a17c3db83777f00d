"""Lookahead planners (issue 11, SPEC §10.7): exact scores, pruning that keeps the optimum."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from possearch import load_config
from possearch.belief import BayesMap, PossibilisticMap
from possearch.belief.profile import ProfileMap, SharedMap
from possearch.mission import place_targets, run_mission
from possearch.planning.base import PlanView, end_poses
from possearch.planning.greedy import GreedyPlanner
from possearch.planning.lookahead import LookaheadPlanner
from possearch.records import STEP_COLUMNS
from possearch.reference.planning import brute_force
from possearch.world.grid import Grid
from possearch.world.motion import ActionSet
from possearch.world.sensor import Band, GaussianCurve
from possearch.world.sensor import SensorKnowledge as Know

A, B, TRUE = (
    GaussianCurve(1200.0, 320.0),
    GaussianCurve(3200.0, 800.0),
    GaussianCurve(1400.0, 368.0),
)
RANGE = 3000.0
ACTIONS = ActionSet(tuple(math.radians(w) for w in np.arange(-0.4, 0.41, 0.1)), (60.0, 120.0))
SPEED = 15.0  # chords 0.9 / 1.8 km on a 12 km x 10 km grid of 1 km cells


def _belief(kind: str, grid: Grid):
    if kind == "shared":
        return SharedMap(grid, Know(Band.from_pair(A, B), 0.01, 0.01, "combined", RANGE), 0.8, 0.8,
                         None, "parameters", 5, 3, (A, B))  # fmt: skip
    if kind == "bayes-single":
        return BayesMap(grid, Know(None, 0.01, 0.01, "combined", RANGE), TRUE, 0.8, 0.8, "single")
    if kind == "bayes":
        return BayesMap(grid, Know(None, 0.01, 0.01, "combined", RANGE), TRUE, 0.8, 0.8, "exact")
    if kind == "possibilistic":
        return PossibilisticMap(
            grid, Know(Band.from_pair(A, B), 0.01, 0.01, "combined", RANGE), 0.8, 0.8
        )
    return ProfileMap(grid, Know(Band.from_pair(A, B), 0.01, 0.01, "combined", RANGE), 0.8, 0.8,
                      None, "parameters", 5, 3, (A, B))  # fmt: skip


def _view(belief, grid, x, y, th):
    poses = np.array([[x, y, th]])
    poses.setflags(write=False)
    return PlanView(grid, poses, 0, SPEED, ACTIONS, belief, 1e-9, 0.0, 0)


def _history(belief, grid, rng, scans=40):
    for _ in range(scans):
        cells, ranges = grid.disk(rng.uniform(0, grid.width_m), rng.uniform(0, grid.height_m),
                                  RANGE)  # fmt: skip
        belief.update(cells, ranges, rng.random(cells.size) < 0.3)


def test_lookahead_1_is_greedy_bit_for_bit():
    sc = load_config("paper")
    rng = np.random.default_rng(0)
    targets = place_targets(rng, sc)
    out = []
    for planner in (GreedyPlanner(), LookaheadPlanner(1)):
        res = run_mission(sc, "bayes-true", targets, np.random.default_rng(5), steps=40,
                          planner=planner, stop_epsilon=0.0)  # fmt: skip
        out.append(res)
    for c in STEP_COLUMNS:
        assert out[0].columns[c].tobytes() == out[1].columns[c].tobytes(), c


@pytest.mark.parametrize("kind", ["bayes", "possibilistic", "profile"])
@pytest.mark.parametrize("depth", [2, 3])
def test_pruned_lookahead_equals_brute_force(kind, depth):
    grid = Grid(30, 24, 1000.0)  # large against the 3 km range, so that the bound can cut
    rng = np.random.default_rng(depth * 10 + len(kind))
    pruned = 0
    cases = 6 if depth == 2 else 3
    for case in range(cases):
        b = _belief(kind, grid)
        if case:  # case 0: the untouched map, where many sequences tie
            _history(b, grid, rng)
        x, y = rng.uniform(1000, 29000), rng.uniform(1000, 23000)
        th = rng.uniform(-math.pi, math.pi)
        view = _view(b, grid, x, y, th)
        planner = LookaheadPlanner(depth)
        got = planner.plan(view, rng).action
        assert got == brute_force(view, depth), (kind, depth, case)
        if depth == 2:  # the NumPy search (other beliefs) prunes soundly too
            assert LookaheadPlanner(2, compiled=False).plan(view, rng).action == got
        pruned += planner.last.pruned


def test_pruning_cuts_and_keeps_the_optimum():
    """Half the map resolved (P = 1e-9): the sequences that turn into it score little, the
    Bayes bound cuts them, and the choice is brute force's. (The possibilistic box bound
    is far looser and cuts only in nearly resolved areas: README "Planners".)"""
    kind = "bayes"
    grid = Grid(30, 24, 1000.0)
    rng = np.random.default_rng(3)
    cut = 0
    for case in range(3):
        b = _belief(kind, grid)
        _history(b, grid, rng)
        x, y = 15000.0 + 500.0 * case, 12000.0
        west = (np.arange(grid.n_cells) % grid.nx) * grid.cell_m < x - 1500.0
        if kind == "bayes":
            b.state[0, west] = 1e-9
        else:
            b.state[0, west], b.state[1, west] = 0.0, 1.0
        b.u_sum = float(np.sum(b.uncertainty(b.state[:, grid.active])))
        view = _view(b, grid, x, y, math.pi / 2)  # heading north along the boundary
        planner = LookaheadPlanner(3)
        assert planner.plan(view, rng).action == brute_force(view, 3), case
        cut += planner.last.pruned
    assert cut > 0


@pytest.mark.parametrize("kind", ["bayes", "bayes-single", "possibilistic", "profile", "shared"])
def test_compiled_scores_equal_the_numpy_reference(kind):
    """Every first action's best sequence score, compiled against NumPy (no pruning in
    either), to 1e-9 of the best score: the two implementations of SPEC §10.7 agree."""
    grid = Grid(16, 12, 1000.0)
    rng = np.random.default_rng(len(kind))
    for depth in (2, 3):
        b = _belief(kind, grid)
        _history(b, grid, rng)
        view = _view(b, grid, 8000.0, 6000.0, rng.uniform(-math.pi, math.pi))
        planner = LookaheadPlanner(depth)
        ex, ey, eth, admissible = end_poses(view)
        got = planner.compiled_best(view, ex, ey, eth, admissible, prune=False)
        want = np.full(len(ACTIONS), -np.inf)
        for seq, score in planner.scores(view, ex, ey, eth, admissible, prune=False):
            want[seq[0]] = max(want[seq[0]], score)
        assert np.isfinite(want).sum() > 10
        np.testing.assert_array_equal(np.isfinite(got), np.isfinite(want))
        ok = np.isfinite(want)
        np.testing.assert_allclose(got[ok], want[ok], rtol=0, atol=1e-9 * np.max(want[ok]))


def test_discounted_lookahead_equals_brute_force():
    grid = Grid(12, 10, 1000.0)
    rng = np.random.default_rng(8)
    for kind in ("bayes", "possibilistic"):
        b = _belief(kind, grid)
        _history(b, grid, rng)
        view = _view(b, grid, 6000.0, 5000.0, 0.3)
        planner = LookaheadPlanner(2, discount=0.5)
        assert planner.plan(view, rng).action == brute_force(view, 2, 0.5)


def test_bayes_joint_reward_of_two_scans_is_the_enumeration_of_outcomes():
    """h(P) - sum over the 4 joint outcomes of p(z1, z2) h(P | z1, z2), per cell."""
    grid = Grid(8, 6, 1000.0)
    b = _belief("bayes", grid)
    rng = np.random.default_rng(4)
    _history(b, grid, rng)
    s1 = grid.disk(3000.0, 3000.0, RANGE)
    s2 = grid.disk(4500.0, 2500.0, RANGE)
    f = 0.01

    def h(p):
        p = np.clip(p, 1e-300, 1 - 1e-16)
        return -(p * np.log2(p) + (1 - p) * np.log2(1 - p))

    total = 0.0
    for c in np.union1d(s1[0], s2[0]):
        p = b.state[0, c]
        ds = []
        for cells, ranges in (s1, s2):
            k = np.nonzero(cells == c)[0]
            if k.size:
                d = float(TRUE(ranges[k])[0])
                ds.append(d + f * (1 - d))
        expected = 0.0
        for z in itertools.product((0, 1), repeat=len(ds)):
            like1 = np.prod([d if zi else 1 - d for d, zi in zip(ds, z, strict=True)])
            like0 = np.prod([f if zi else 1 - f for zi in z])
            pz = p * like1 + (1 - p) * like0
            expected += pz * h(p * like1 / pz)
        total += h(p) - expected
    assert b.reward_of_scans([s1, s2]) == pytest.approx(total / grid.n_active, rel=1e-10)
    # and it is less than the two single-scan rewards summed (the second scan overlaps)
    assert b.reward_of_scans([s1, s2]) < b.reward_of_scans([s1]) + b.reward_of_scans([s2])
