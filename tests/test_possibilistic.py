import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from possearch.belief import (
    PossibilisticMap,
    interval_possibilities,
    possibilistic_posterior,
    possibilistic_uncertainty,
)
from possearch.reference.beliefs import full_information
from possearch.world.sensor import Band, GaussianCurve
from possearch.world.sensor import SensorKnowledge as Know

edge = st.one_of(st.sampled_from([0.0, 1e-300, 1e-9, 0.5, 1 - 1e-9, 1.0]), st.floats(0, 1))


@st.composite
def interval(draw):
    a, b = draw(edge), draw(edge)
    return min(a, b), max(a, b)


def test_interval_possibilities_hand_values():
    # [0.2, 0.7]: m = max(0.8, 0.7) = 0.8 -> X1 = 0.875, X0 = 1
    # [0.6, 0.9]: m = max(0.4, 0.9) = 0.9 -> X1 = 1, X0 = 0.4/0.9
    # precise F = 0.005: X1 = 0.005/0.995, X0 = 1
    x1, x0 = interval_possibilities(np.array([0.2, 0.6, 0.005]), np.array([0.7, 0.9, 0.005]))
    np.testing.assert_allclose(x1, [0.875, 1.0, 0.005 / 0.995], rtol=1e-15)
    np.testing.assert_allclose(x0, [1.0, 0.4 / 0.9, 1.0], rtol=1e-15)


def test_update_hand_values():
    # from total ignorance (1, 1), D1 = 0.875, D0 = 1, F1 = 0.005/0.995, F0 = 1
    f1 = 0.005 / 0.995
    pi1, pi0, imp = possibilistic_posterior(
        np.array([1.0, 1.0]),
        np.array([1.0, 1.0]),
        np.array([True, False]),
        np.array([0.875, 0.875]),
        np.array([1.0, 1.0]),
        f1,
        1.0,
    )
    # report: m = max(0.875, f1) = 0.875 -> Pi1 = 1, Pi0 = f1/0.875 = 0.0057430...
    # no report: both factors 1 -> unchanged
    np.testing.assert_allclose(pi1, [1.0, 1.0])
    np.testing.assert_allclose(pi0, [f1 / 0.875, 1.0], rtol=1e-15)
    assert not imp.any()
    # D0 = 0.4/0.9 (band [0.6, 0.9]), no report: Pi1 = 0.444..., Pi0 = 1
    pi1, pi0, _ = possibilistic_posterior(
        np.array([1.0]),
        np.array([1.0]),
        np.array([False]),
        np.array([1.0]),
        np.array([0.4 / 0.9]),
        f1,
        1.0,
    )
    np.testing.assert_allclose([pi1[0], pi0[0]], [0.4 / 0.9, 1.0], rtol=1e-15)


def test_uncertainty_is_min_for_normalised_cells():
    pi1 = np.array([1.0, 0.3, 1.0])
    pi0 = np.array([0.2, 1.0, 1.0])
    # 1 - |Pi1 - Pi0| = min(Pi0, Pi1) = Pi0 + Pi1 - 1 when max = 1
    np.testing.assert_allclose(possibilistic_uncertainty(pi1, pi0), np.minimum(pi1, pi0))
    np.testing.assert_allclose(possibilistic_uncertainty(pi1, pi0), pi0 + pi1 - 1)


@given(st.lists(st.tuples(st.booleans(), interval(), interval()), min_size=1, max_size=40))
def test_maps_stay_normalised_under_any_sequence(seq):
    pi1 = np.ones(1)
    pi0 = np.ones(1)
    for report, (dlo, dhi), (flo, fhi) in seq:
        d1, d0 = interval_possibilities(dlo, dhi)
        f1, f0 = interval_possibilities(flo, fhi)
        n1, n0, imp = possibilistic_posterior(pi1, pi0, np.array([report]), d1, d0, f1, f0)
        assert np.isfinite(n1).all() and np.isfinite(n0).all()
        assert max(n1[0], n0[0]) == 1.0
        assert 0.0 <= n1[0] <= 1.0 and 0.0 <= n0[0] <= 1.0
        if imp[0]:
            assert (n1[0], n0[0]) == (pi1[0], pi0[0])
        pi1, pi0 = n1, n0


def test_impossible_observation_counted():
    # D_lo = D_hi = 0 -> D1 = 0; F = 0 -> F1 = 0: a report is impossible
    zero = GaussianCurve(-1e9, 1.0)
    m = PossibilisticMap(2, Know(Band(zero, zero), 0.0, 0.0, detection_model="paper"))
    m.update(np.array([0, 1]), np.array([10.0, 10.0]), np.array([True, False]))
    assert m.impossible == 1
    np.testing.assert_array_equal(m.state, np.ones((2, 2)))


def _paper_band():
    return Band.from_pair(GaussianCurve(3000.0, 800.0), GaussianCurve(8000.0, 2000.0))


def test_reward_is_hypothesised_decrease_of_G():
    m = PossibilisticMap(10, Know(_paper_band(), 0.005, 0.005), zeta=0.8)
    m.state[0] = [1, 1, 1, 0.5, 1, 1, 0.2, 1, 1, 1]
    m.state[1] = [1, 0.1, 0.15, 1, 1, 0.5, 1, 1, 1, 1]
    cells = np.array([1, 2, 3, 4, 5])
    ranges = np.array([1000.0, 4000.0, 2000.0, 6000.0, 500.0])
    # naive: hypothesise reports where Pi1 - Pi0 > 0.8 (cells 1 and 2), update a copy of
    # the whole map, compare G before and after
    d1, d0 = m.params(ranges)
    pi1, pi0 = m.state[0].copy(), m.state[1].copy()
    rep = (pi1[cells] - pi0[cells]) > 0.8
    assert rep.tolist() == [True, True, False, False, False]
    n1, n0, _ = possibilistic_posterior(pi1[cells], pi0[cells], rep, d1, d0, m.f1, m.f0)
    g_before = 1 - np.abs(pi1 - pi0).mean()
    pi1[cells], pi0[cells] = n1, n0
    g_after = 1 - np.abs(pi1 - pi0).mean()
    got = m.reward_of_scans([(cells, ranges)])  # the NumPy reference of the reward
    assert got == pytest.approx(g_before - g_after, rel=1e-12)


def test_running_G_matches_full_sum_after_updates():
    rng = np.random.default_rng(0)
    m = PossibilisticMap(50, Know(_paper_band(), 0.001, 0.01))
    for _ in range(200):
        cells = rng.choice(50, size=12, replace=False)
        ranges = rng.uniform(0, 10000, size=12)
        m.update(cells, ranges, rng.random(12) < 0.3)
    assert m.information == pytest.approx(full_information(m), abs=1e-12)
    assert m.n_estimates == int(np.count_nonzero(m.state[0] - m.state[1] > m.tau))
    assert np.all(np.maximum(m.state[0], m.state[1]) == 1.0)
