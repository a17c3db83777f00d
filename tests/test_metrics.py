import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from possearch.metrics import ospa
from possearch.reference.metrics import ospa_bruteforce

points = st.lists(
    st.tuples(st.floats(-100, 100), st.floats(-100, 100)), min_size=0, max_size=6
).map(lambda p: np.array(p, dtype=float).reshape(-1, 2))


def test_hand_values():
    # one pair at distance 5, c = 10
    assert ospa(np.array([[0.0, 0.0]]), np.array([[3.0, 4.0]]), 10.0) == pytest.approx(5.0)
    # m = 1, n = 2, p = 1: (5 + 10 * 1) / 2 = 7.5
    y = np.array([[3.0, 4.0], [100.0, 0.0]])
    assert ospa(np.array([[0.0, 0.0]]), y, 10.0) == pytest.approx(7.5)
    # p = 2: sqrt((25 + 100) / 2) = sqrt(62.5)
    assert ospa(np.array([[0.0, 0.0]]), y, 10.0, 2.0) == pytest.approx(62.5**0.5)
    # both empty: 0; one empty: c
    assert ospa(np.zeros((0, 2)), np.zeros((0, 2)), 10.0) == 0.0
    assert ospa(np.zeros((0, 2)), y, 10.0) == 10.0
    assert ospa(y, np.zeros((0, 2)), 10.0) == 10.0


def test_cut_off_caps_distances():
    # distance 50 > c = 10: contributes c
    assert ospa(np.array([[0.0, 0.0]]), np.array([[50.0, 0.0]]), 10.0) == pytest.approx(10.0)


@given(points, points, st.sampled_from([1.0, 2.0]), st.sampled_from([5.0, 30.0, 500.0]))
def test_matches_bruteforce(x, y, p, c):
    assert ospa(x, y, c, p) == pytest.approx(ospa_bruteforce(x, y, c, p), rel=1e-9, abs=1e-9)


@given(points, points, points)
def test_is_a_metric(x, y, z):
    c = 30.0
    dxy, dyx = ospa(x, y, c), ospa(y, x, c)
    assert dxy == pytest.approx(dyx, abs=1e-9)
    assert 0.0 <= dxy <= c + 1e-12
    assert ospa(x, x, c) == pytest.approx(0.0, abs=1e-9)
    assert ospa(x, y, c) <= ospa(x, z, c) + ospa(z, y, c) + 1e-9


def test_zero_only_for_equal_sets():
    x = np.array([[0.0, 0.0], [1.0, 1.0]])
    assert ospa(x, x[::-1], 10.0) == 0.0
    assert ospa(x, x + 1e-3, 10.0) > 0.0
    assert ospa(x, x[:1], 10.0) > 0.0


def test_compiled_costs_match_the_numpy_reference():
    from possearch.metrics import _costs, _costs_numpy

    rng = np.random.default_rng(3)
    x, y = rng.uniform(0, 3, (7, 2)), rng.uniform(0, 3, (5, 2))
    for order in (1.0, 2.0, 3.5):
        a = _costs(x, y, 1.0, order)
        b = _costs_numpy(x, y, 1.0, order)
        np.testing.assert_allclose(a[0], b[0], rtol=1e-14, atol=0)
        np.testing.assert_array_equal(a[1], b[1])
        np.testing.assert_array_equal(a[2], b[2])
