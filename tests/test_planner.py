import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from possearch.planning.base import choose_action


def test_best_admissible_action_wins():
    r = np.array([0.1, 0.5, 0.9, 0.3])
    adm = np.array([True, True, False, True])
    assert choose_action(r, adm, np.zeros(4)) == 1


def test_ties_go_to_the_first_action():
    # 0.5 and 0.5 + 4e-10 are within 1e-9 * max(1, 0.5): tie, the first wins
    r = np.array([0.2, 0.5, 0.5 + 4e-10, 0.1])
    assert choose_action(r, np.ones(4, dtype=bool), np.zeros(4)) == 1
    # 0.5 + 2e-9 is not within the band
    r = np.array([0.2, 0.5, 0.5 + 2e-9, 0.1])
    assert choose_action(r, np.ones(4, dtype=bool), np.zeros(4)) == 2


def test_tie_band_is_relative_for_large_rewards():
    # |best| = 1e4: band 1e-5
    r = np.array([1e4 - 5e-6, 1e4])
    assert choose_action(r, np.ones(2, dtype=bool), np.zeros(2)) == 0


def test_no_admissible_action_falls_back_to_nearest_centre():
    r = np.array([0.9, 0.1, 0.5])
    assert choose_action(r, np.zeros(3, dtype=bool), np.array([5.0, 2.0, 2.0])) == 1


@given(
    st.lists(st.floats(-1.0, 1.0), min_size=1, max_size=20),
    st.data(),
)
def test_compiled_choice_is_the_same_rule(rewards, data):
    from possearch.planning import _kernels as kernels

    n = len(rewards)
    r = np.array(rewards)
    # near-ties on purpose: copies of the best shifted by less and more than the band
    if n > 2:
        r[1] = r[0] + data.draw(st.sampled_from([0.0, 4e-10, 2e-9, -4e-10]))
    adm = np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    ex = np.array(data.draw(st.lists(st.floats(-1e5, 2e5), min_size=n, max_size=n)))
    ey = np.array(data.draw(st.lists(st.floats(-1e5, 2e5), min_size=n, max_size=n)))
    cx, cy = 5e4, 4.5e4
    want = choose_action(r, adm, np.hypot(ex - cx, ey - cy))
    assert kernels.choose(r, adm, ex, ey, cx, cy, 1e-9) == want
    np.testing.assert_array_equal(
        kernels.inside(ex, ey, 1e5, 9e4), (ex >= 0) & (ex <= 1e5) & (ey >= 0) & (ey <= 9e4)
    )
