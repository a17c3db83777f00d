"""The fast mission against the whole-map naive implementation of benchmarks/naive.py."""

import numpy as np
import pytest

from benchmarks.naive import naive_mission
from possearch.config.scenario import load_preset
from possearch.mission import fly

METHODS = ["possibilistic", "bayes-true", "bayes-mid", "bayes-lo", "bayes-hi"]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("seed", [1, 2])
def test_fast_and_naive_fly_the_same_mission(small, method, seed):
    fast = fly(small, method, seed, steps=40)
    slow = naive_mission(small, method, seed, steps=40)
    # the same actions, so the same path up to the rounding of the two CT formulas
    for c in ("turn_rate_rad_s", "duration_s", "n_estimates", "true_positives"):
        np.testing.assert_array_equal(fast.columns[c], slow[c], err_msg=c)
    np.testing.assert_allclose(fast.columns["x_m"], slow["x_m"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(fast.columns["y_m"], slow["y_m"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(fast.columns["information"], slow["information"], atol=1e-12)
    np.testing.assert_allclose(fast.columns["ospa_m"], slow["ospa_m"], rtol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["possibilistic", "bayes-true", "bayes-mid"])
def test_fast_and_naive_agree_on_the_paper_preset(method):
    sc = load_preset("paper")
    fast = fly(sc, method, 1, steps=120)
    slow = naive_mission(sc, method, 1, steps=120)
    for c in ("turn_rate_rad_s", "duration_s", "n_estimates", "true_positives"):
        np.testing.assert_array_equal(fast.columns[c], slow[c], err_msg=c)
    np.testing.assert_allclose(fast.columns["x_m"], slow["x_m"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(fast.columns["ospa_m"], slow["ospa_m"], rtol=1e-9)
