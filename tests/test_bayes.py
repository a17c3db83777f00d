import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from possearch.belief import BayesMap, bayes_posterior, binary_entropy, expected_entropy
from possearch.reference.beliefs import full_information
from possearch.world.grid import Grid
from possearch.world.sensor import GaussianCurve
from possearch.world.sensor import SensorKnowledge as Know

prob = st.floats(0.0, 1.0)
edge_prob = st.one_of(st.sampled_from([0.0, 1e-300, 1e-12, 0.5, 1 - 1e-12, 1.0]), prob)


def test_update_hand_values():
    # P = 0.5, D = 0.9, F = 0.1: report 0.45/(0.45+0.05) = 0.9; none 0.05/(0.05+0.45) = 0.1
    p = np.array([0.5, 0.5])
    got, imp = bayes_posterior(p, np.array([True, False]), np.array([0.9, 0.9]), 0.1)
    np.testing.assert_allclose(got, [0.9, 0.1], rtol=1e-15)
    assert not imp.any()
    # P = 0.2, D = 0.6, F = 0.05: report 0.12/(0.12+0.04) = 0.75;
    # none 0.08/(0.08 + 0.95*0.8) = 0.08/0.84 = 0.095238095238...
    got, _ = bayes_posterior(
        np.array([0.2, 0.2]), np.array([True, False]), np.array([0.6, 0.6]), 0.05
    )
    np.testing.assert_allclose(got, [0.75, 0.08 / 0.84], rtol=1e-14)


def test_entropy_hand_values():
    # h(0.5) = 1 bit; h(0.25) = 0.5 + 0.75 log2(4/3) = 0.8112781244591328; h(0) = h(1) = 0
    np.testing.assert_allclose(
        binary_entropy(np.array([0.5, 0.25, 0.0, 1.0])),
        [1.0, 0.8112781244591328, 0.0, 0.0],
        rtol=1e-15,
        atol=0,
    )


def test_expected_entropy_hand_value():
    # P = 0.5, D = 0.9, F = 0.1: q = 0.5; posteriors 0.9 and 0.1 both have h = 0.4689955935892812
    e = expected_entropy(np.array([0.5]), np.array([0.9]), 0.1)[0]
    assert e == pytest.approx(0.4689955935892812, rel=1e-14)


@given(p=edge_prob, d=edge_prob, f=edge_prob, report=st.booleans())
def test_update_stays_a_probability_and_never_nan(p, d, f, report):
    got, imp = bayes_posterior(np.array([p]), np.array([report]), np.array([d]), f)
    assert np.isfinite(got).all()
    assert 0.0 <= got[0] <= 1.0
    if imp[0]:
        assert got[0] == p  # an impossible observation keeps the prior


@given(p=prob, d=prob, report=st.booleans())
def test_update_with_d_equal_f_is_identity(p, d, report):
    got, imp = bayes_posterior(np.array([p]), np.array([report]), np.array([d]), d)
    assert not imp[0] or got[0] == p
    assert got[0] == pytest.approx(p, abs=1e-12)


@given(p=prob, d=prob, f=prob)
def test_expected_entropy_matches_enumeration_and_never_increases_on_average(p, d, f):
    # naive oracle: enumerate the two outcomes with scalar arithmetic
    q = d * p + f * (1 - p)

    def h(x):
        return 0.0 if x <= 0 or x >= 1 else -(x * math.log2(x) + (1 - x) * math.log2(1 - x))

    total = 0.0
    if q > 0:
        total += q * h(d * p / q)
    if q < 1:
        total += (1 - q) * h((1 - d) * p / (1 - q))
    e = expected_entropy(np.array([p]), np.array([d]), f)[0]
    assert np.isfinite(e)
    assert e == pytest.approx(total, abs=1e-9)
    # information never hurts on average: E[h(P')] <= h(P) (concavity of h)
    assert e <= h(p) + 1e-12


@given(st.lists(st.tuples(st.booleans(), edge_prob, edge_prob), min_size=1, max_size=30))
def test_map_sequences_stay_in_unit_interval(seq):
    # a map with a 2-cell sensing area, driven by random (report, D, F) sequences
    m = BayesMap(3, Know(None, 0.01), lambda r: np.full(np.shape(r), 0.5))
    for report, d, f in seq:
        m.pd = lambda r, d=d: np.full(np.shape(r), d)
        m.false_alarm = f
        m.update(np.array([0, 2]), np.array([0.0, 0.0]), np.array([report, not report]))
        assert np.isfinite(m.state).all()
        assert ((m.state >= 0) & (m.state <= 1)).all()
        assert m.information == pytest.approx(full_information(m), abs=1e-12)
        assert m.n_estimates == int(np.count_nonzero(m.state[0] > m.tau))


def test_impossible_observation_is_counted_not_propagated():
    # D~ = 1 (paper model, D = 1) and P = 1: a non-report is impossible
    m = BayesMap(2, Know(None, 0.0, detection_model="paper"), lambda r: np.ones(np.shape(r)))
    m.state[0] = 1.0
    m.update(np.array([0, 1]), np.array([0.0, 0.0]), np.array([False, True]))
    assert m.impossible == 1
    np.testing.assert_array_equal(m.state[0], [1.0, 1.0])


def _row_map():
    # ten 1 km cells in a row; a scan from (2.3 km, 0.5 km) with a 6 km range sees cells 0..8
    pd = GaussianCurve(3000.0, 800.0)
    m = BayesMap(Grid(10, 1, 1000.0), Know(None, 0.005, max_range_m=6000.0), pd)
    m.state[0] = np.linspace(0.05, 0.95, 10)
    return m, pd


def test_reward_is_exact_expected_entropy_decrease():
    m, pd = _row_map()
    x, y = 2300.0, 500.0
    centres = (np.arange(10) + 0.5) * 1000.0
    ranges = np.abs(centres - x)
    cells = np.nonzero(ranges <= 6000.0)[0]
    d = 1 - (1 - pd(ranges[cells])) * (1 - 0.005)
    p = m.state[0, cells]
    expect = (binary_entropy(p) - expected_entropy(p, d, 0.005)).sum() / 10
    got = m.rewards_at(np.array([x]), np.array([y]), np.array([True]))[0]
    assert got == pytest.approx(expect, rel=1e-12)
    assert got > 0


def test_multi_scan_reward_reduces_to_single_scan():
    m, _ = _row_map()
    cells, ranges = m.grid.disk(2300.0, 500.0, 6000.0)
    one = m.rewards_at(np.array([2300.0]), np.array([500.0]), np.array([True]))[0]
    assert m.reward_of_scans([(cells, ranges)]) == pytest.approx(one, rel=1e-12)


def test_multi_scan_reward_matches_brute_force_tree():
    # two scans of one cell: enumerate the 4 outcome sequences by hand
    d1, d2, f, p = 0.7, 0.4, 0.05, 0.3
    m = BayesMap(
        1, Know(None, f, detection_model="paper"), lambda r: np.where(np.asarray(r) < 1, d1, d2)
    )
    m.state[0] = p

    def h(x):
        return 0.0 if x <= 0 or x >= 1 else -(x * math.log2(x) + (1 - x) * math.log2(1 - x))

    total = 0.0
    for r1 in (True, False):
        q1 = d1 * p + f * (1 - p)
        w1 = q1 if r1 else 1 - q1
        p1 = (d1 * p / q1) if r1 else ((1 - d1) * p / (1 - q1))
        for r2 in (True, False):
            q2 = d2 * p1 + f * (1 - p1)
            w2 = q2 if r2 else 1 - q2
            p2 = (d2 * p1 / q2) if r2 else ((1 - d2) * p1 / (1 - q2))
            total += w1 * w2 * h(p2)
    cell = np.array([0])
    got = m.reward_of_scans([(cell, np.array([0.0])), (cell, np.array([2.0]))])
    assert got == pytest.approx(h(p) - total, rel=1e-12)
