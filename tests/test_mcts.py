"""Tree search (issue 11, SPEC §10.7): seeded, unbiased, and the optimum with a budget."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_lookahead import ACTIONS, RANGE, _belief, _history, _view

from possearch import ConfigError, fly, load_config
from possearch.planning._search import sampled_returns
from possearch.planning.base import end_poses
from possearch.planning.lookahead import LookaheadPlanner
from possearch.planning.mcts import TreeSearchPlanner
from possearch.records import STEP_COLUMNS
from possearch.world.grid import Grid


@pytest.mark.parametrize("belief", ["bayes-true", "possibilistic"])
def test_same_seed_flies_the_same_path(belief):
    sc = load_config("paper", sets=["planner.iterations=150", "planner.depth=3"])
    a, b = (fly(sc, f"{belief}:mcts", 7, 1, steps=12, stop_epsilon=0.0) for _ in range(2))
    for c in STEP_COLUMNS:
        if c != "elapsed_s":
            assert a.columns[c].tobytes() == b.columns[c].tobytes(), c
    assert np.all(a.columns["planner_evaluations"] == 150 * 3)  # every iteration scans 3 times


def test_the_planner_stream_is_what_varies_the_search():
    """Two decisions from one state on two seeds: the Bayes tree samples outcomes, so the
    visit counts differ; on one seed they repeat."""
    grid = Grid(16, 12, 1000.0)
    b = _belief("bayes", grid)
    _history(b, grid, np.random.default_rng(1))
    view = _view(b, grid, 8000.0, 6000.0, 0.4)
    out = []
    for seed in (1, 1, 2):
        p = TreeSearchPlanner(3, 300)
        p.plan(view, np.random.default_rng(seed))
        out.append(p.last.visits)
    np.testing.assert_array_equal(out[0], out[1])
    assert not np.array_equal(out[0], out[2])


@pytest.mark.parametrize("kind", ["bayes", "possibilistic"])
def test_sampled_returns_are_unbiased_for_the_joint_reward(kind):
    """The tree's return of a fixed three-scan sequence: Bayes, its mean over 4 000 sampled
    outcome strings equals the exact joint reward within 4 standard errors; possibilistic,
    every sample equals the hypothesis chain (deterministic) to 1e-12."""
    grid = Grid(12, 10, 1000.0)
    b = _belief(kind, grid)
    _history(b, grid, np.random.default_rng(2))
    xs = np.array([4000.0, 5200.0, 6100.0])
    ys = np.array([5000.0, 5600.0, 4800.0])
    want = b.reward_of_scans([grid.disk(x, y, RANGE) for x, y in zip(xs, ys, strict=True)])
    form, ta, tb, tt = b.form
    got = sampled_returns(form, ta, tb, tt, b.state.copy(), grid.form, RANGE, 0.0, xs, ys,
                          1.0, 4000, 12345) / grid.n_active  # fmt: skip
    if kind == "bayes":
        se = got.std(ddof=1) / math.sqrt(got.size)
        assert se > 0.0
        assert abs(got.mean() - want) < 4.0 * se
    else:
        np.testing.assert_allclose(got, want, rtol=1e-12)


@pytest.mark.parametrize("kind", ["bayes", "possibilistic"])
def test_a_large_budget_finds_the_brute_force_optimum(kind):
    """Depth 2 on a 12 km x 10 km map (342 sequences) with 20 000 iterations: the most
    visited first action is the exhaustive lookahead's, on every state whose best first
    action leads the second by 3 % (UCT converges to the optimum when it is clear; a
    near-tie would need an unbounded budget). At least four such states are checked."""
    grid = Grid(12, 10, 1000.0)
    rng = np.random.default_rng(11 + len(kind))
    checked = 0
    for _ in range(12):
        b = _belief(kind, grid)
        _history(b, grid, rng, scans=20)
        view = _view(b, grid, rng.uniform(3000, 9000), rng.uniform(3000, 7000),
                     rng.uniform(-math.pi, math.pi))  # fmt: skip
        lookahead = LookaheadPlanner(2)
        ex, ey, eth, admissible = end_poses(view)
        best = np.sort(lookahead.compiled_best(view, ex, ey, eth, admissible, prune=False))[::-1]
        if not best[0] > 0 or best[1] > 0.97 * best[0]:
            continue
        want = lookahead.plan(view, rng).action
        got = TreeSearchPlanner(2, 20_000).plan(view, np.random.default_rng(0)).action
        assert got == want
        checked += 1
    assert checked >= 4


def test_mcts_settings_are_checked():
    with pytest.raises(ConfigError, match="planner.iterations"):
        load_config("paper", sets=["planner.iterations=0"])
    with pytest.raises(ConfigError, match="planner.exploration"):
        load_config("paper", sets=["planner.exploration=-1"])
    assert len(ACTIONS) == 18
