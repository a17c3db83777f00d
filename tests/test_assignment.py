import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from possearch.assignment import IncrementalOSPA
from possearch.metrics import ospa
from possearch.reference.metrics import ospa_bruteforce


@st.composite
def scenario(draw):
    n = draw(st.integers(0, 12))
    seed = draw(st.integers(0, 2**32 - 1))
    ops = draw(st.lists(st.tuples(st.booleans(), st.integers(0, 30)), min_size=1, max_size=60))
    order = draw(st.sampled_from([1.0, 2.0]))
    cutoff = draw(st.sampled_from([3.0, 20.0, 200.0]))
    return n, seed, ops, order, cutoff


@given(scenario())
def test_matches_a_fresh_assignment_after_every_change(case):
    """Oracle: SciPy's linear_sum_assignment on the current sets (and brute force when small)."""
    n, seed, ops, order, cutoff = case
    rng = np.random.default_rng(seed)
    targets = rng.uniform(0, 50, (n, 2))
    inc = IncrementalOSPA(targets, cutoff, order)
    current: dict[int, np.ndarray] = {}
    for add, key in ops:
        if add and key not in current:
            xy = rng.uniform(-10, 60, 2)
            current[key] = xy
            inc.add_many([key], xy[None, :])
        elif not add and key in current:
            del current[key]
            inc.remove(key)
        else:
            continue
        est = np.array(list(current.values())).reshape(-1, 2)
        want = ospa(est, targets, cutoff, order)
        assert abs(inc.value - want) <= 1e-9 * cutoff, (inc.value, want)
        if len(est) <= 5 and n <= 5:
            assert abs(inc.value - ospa_bruteforce(est, targets, cutoff, order)) <= 1e-9 * cutoff
        # the matching is a matching: no column used twice
        used = inc.rmatch[inc.active & (inc.rmatch >= 0)]
        assert len(used) == len(set(used.tolist()))


def test_hand_case_and_growth():
    # targets at (0,0) and (10,0), c = 100, p = 1; estimates (1,0) and (9,0): OSPA = 1
    inc = IncrementalOSPA(np.array([[0.0, 0.0], [10.0, 0.0]]), 100.0, 1.0)
    inc.add_many([1, 2], np.array([[1.0, 0.0], [9.0, 0.0]]))
    assert abs(inc.value - 1.0) < 1e-12
    # a third estimate far away: (1 + 1 + 100) / 3 = 34
    inc.add_many([3], np.array([[500.0, 0.0]]))
    assert abs(inc.value - 34.0) < 1e-12
    inc.remove(1)  # left (9,0) and (500,0): best pairs (9,0)->(10,0): (1 + 100)/2
    assert abs(inc.value - 50.5) < 1e-12
    many = np.random.default_rng(0).uniform(0, 10, (300, 2))  # past the initial capacity
    inc.add_many(list(range(10, 310)), many)
    assert inc.m == 302
