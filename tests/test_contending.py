"""The greedy choice without every Bayes reward (issue 37): each action's reward bounded
without a logarithm, the exact reward only where SPEC §5's tie rule may choose. The bound
must lie above the exact sum (bits included), the rewards scored must be the full kernel's
bits, and the choice must be the one the full reward vector gives."""

from __future__ import annotations

import numpy as np
import pytest

from possearch.belief._bayes_kernels import TANGENT_BINS, tangent_bounds
from possearch.belief._kernels import pose_rewards_split
from possearch.belief.bayes import BayesMap, binary_entropy, entropy_tangents
from possearch.config.scenario import load_config
from possearch.methods import make_belief
from possearch.mission import fly
from possearch.planning._kernels import choose

PAPER = load_config("paper")


def test_every_tangent_line_lies_above_the_entropy() -> None:
    t = entropy_tangents()
    assert t.shape == (TANGENT_BINS + 1, 3)
    q = np.concatenate([np.linspace(0.0, 1.0, 20_001), np.geomspace(1e-12, 1e-3, 200)])
    q = np.concatenate([q, 1.0 - q])
    h = binary_entropy(q)
    for k in range(0, TANGENT_BINS + 1, 7):
        assert np.all(t[k, 0] + t[k, 1] * q >= h - 1e-15), k
    # each line touches h at its bin's middle (clipped inside for the last row)
    c = np.minimum((np.arange(TANGENT_BINS + 1) + 0.5) / TANGENT_BINS, 1 - 0.5 / TANGENT_BINS)
    np.testing.assert_allclose(t[:, 0] + t[:, 1] * c, binary_entropy(c), rtol=0, atol=1e-14)
    assert t[0, 2] == np.max(np.abs(t[:, 0]) + np.abs(t[:, 1]))


def _states(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    """Maps a search leaves and the edges: ignorance, near-certain cells, exact 0 and 1."""
    out = [np.full(n, 0.5), rng.uniform(0, 1, n), rng.beta(0.05, 0.05, n)]
    edge = rng.choice([0.0, 1.0, 1e-300, 1 - 1e-16, 0.5, 1e-9], n)
    out.append(edge)
    mixed = rng.uniform(0, 1, n)
    mixed[rng.uniform(size=n) < 0.6] = 1e-6
    out.append(mixed)
    return [s[None, :].copy() for s in out]


def _poses(rng: np.random.Generator, b: BayesMap, k: int) -> tuple[np.ndarray, ...]:
    """``k`` end poses close together (as a fan of turns is), some near and over the edge."""
    w, h = b.grid.width_m, b.grid.height_m
    x0, y0 = rng.uniform(-0.05 * w, 1.05 * w), rng.uniform(-0.05 * h, 1.05 * h)
    ex = x0 + rng.normal(0, 1500.0, k)
    ey = y0 + rng.normal(0, 1500.0, k)
    adm = rng.uniform(size=k) < 0.85
    return ex, ey, adm


@pytest.mark.parametrize("method", ["bayes-true", "bayes-mid"])
def test_the_bound_lies_above_the_exact_sum_and_close_to_it(method: str) -> None:
    b = make_belief(PAPER, method)
    form, ta, tb, tt = b.form
    assert form.exact and form.table is not None
    rng = np.random.default_rng(7)
    g = b.grid.form
    for state in _states(rng, b.grid.n_cells):
        for _ in range(6):
            ex, ey, adm = _poses(rng, b, 18)
            args = (state, g, b.max_range_m, b.altitude_m, ex, ey, adm)
            exact = pose_rewards_split(form, ta, tb, tt, *args)
            bound = tangent_bounds(form, ta, tb, tt, entropy_tangents(), *args)
            assert np.all(bound[~adm] == -np.inf)
            assert np.all(bound[adm] >= exact[adm])
            # the tangent errs at most h''(q) (bin / 2)^2 / 2 per cell; q >= F here
            assert np.all(bound[adm] - exact[adm] <= 1e-3 + 1e-4 * np.abs(exact[adm]))


@pytest.mark.parametrize("method", ["bayes-true", "bayes-mid"])
@pytest.mark.parametrize("tie", [0.0, 1e-9, 1e-3, 0.05, 0.9])
def test_contending_rewards_keep_the_bits_and_the_choice(method: str, tie: float) -> None:
    b = make_belief(PAPER, method)
    rng = np.random.default_rng(int(tie * 1e9) % 1000 + 3)
    cx, cy = b.grid.centre
    scored = 0
    for state in _states(rng, b.grid.n_cells):
        b.state = state
        for _ in range(5):
            ex, ey, adm = _poses(rng, b, 18)
            full = b.rewards_at(ex, ey, adm)
            some = b.contending_rewards(ex, ey, adm, tie)
            kept = np.isfinite(some)
            assert np.array_equal(full[kept].view(np.int64), some[kept].view(np.int64))
            assert np.all(some[~adm] == 0.0)
            if adm.any():
                best = full[adm].max()
                left = adm & ~kept
                assert np.all(full[left] < best - tie * abs(best))
            assert choose(full, adm, ex, ey, cx, cy, tie) == choose(some, adm, ex, ey, cx, cy, tie)
            scored += int(np.count_nonzero(kept & adm))
    assert scored > 0


def test_a_nan_in_the_map_is_scored_as_the_full_kernel_scores_it() -> None:
    b = make_belief(PAPER, "bayes-true")
    b.state = b.state.copy()
    b.state[0, :] = 0.3
    cx, cy = b.grid.centre
    g = b.grid
    b.state[0, int(cy // g.cell_m) * g.nx + int(cx // g.cell_m)] = np.nan  # at the centre
    ex = cx + np.array([0.0, 20_000.0, -20_000.0])
    ey = cy + np.zeros(3)
    adm = np.ones(3, bool)
    full = b.rewards_at(ex, ey, adm)
    some = b.contending_rewards(ex, ey, adm, 1e-9)
    assert np.isnan(full[0]) and np.isnan(some[0])
    assert choose(full, adm, ex, ey, cx, cy, 1e-9) == choose(some, adm, ex, ey, cx, cy, 1e-9)


def test_beliefs_without_the_bound_score_every_action() -> None:
    """The single-outcome reward and the possibilistic maps: every action, exactly."""
    rng = np.random.default_rng(1)
    for method, sets in (("bayes-true", ['search.bayes_reward="single"']), ("possibilistic", [])):
        b = make_belief(load_config("paper", sets=sets), method)
        ex, ey, adm = _poses(rng, b, 18)
        full = b.rewards_at(ex, ey, adm)
        assert np.array_equal(b.contending_rewards(ex, ey, adm, 1e-9), full)


@pytest.mark.parametrize("method", ["bayes-true", "bayes-mid"])
def test_a_mission_is_the_same_with_every_reward_scored(method: str, monkeypatch) -> None:
    """The greedy planner's choice through the bound flies the mission the full reward
    vector flies, to the last bit of every step column."""
    fast = fly(PAPER, method, seed=3, steps=80)
    monkeypatch.setattr(
        BayesMap, "contending_rewards", lambda self, ex, ey, adm, tie: self.rewards_at(ex, ey, adm)
    )
    slow = fly(PAPER, method, seed=3, steps=80)
    assert fast.columns.keys() == slow.columns.keys()
    for k in fast.columns:
        assert np.asarray(fast.columns[k]).tobytes() == np.asarray(slow.columns[k]).tobytes(), k
