"""Issue 4, numerical safety: no NaN or inf in any map or metric, whatever the inputs."""

import copy
import warnings

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from possearch.config.scenario import from_dict
from possearch.methods import make_belief
from possearch.mission import fly
from possearch.records import STEP_COLUMNS
from possearch.reference import beliefs as reference
from possearch.world.build import world
from tests.conftest import small_dict

edge = st.sampled_from([0.0, 1e-12, 1e-3, 0.5, 1 - 1e-12, 1.0])


@st.composite
def extreme(draw):
    d = copy.deepcopy(small_dict())
    f = draw(edge)
    lo, hi = sorted((draw(edge), draw(edge)))
    lo, hi = min(lo, f), max(hi, f)
    d["sensor"].update(
        false_alarm=f,
        false_alarm_lo=lo,
        false_alarm_hi=hi,
        detection_model=draw(st.sampled_from(["combined", "paper"])),
    )
    # degenerate bands: a = b (zero width), or curves that are ~1 or ~0 everywhere
    kind = draw(st.sampled_from(["normal", "equal", "ones", "zeros"]))
    if kind == "equal":
        d["sensor"]["pd_a"] = d["sensor"]["pd_b"] = d["sensor"]["pd_true"]
    elif kind == "ones":
        for k in ("pd_a", "pd_b", "pd_true"):
            d["sensor"][k] = {"kind": "table", "range_m": [0.0, 1e4], "pd": [1.0, 1.0]}
    elif kind == "zeros":
        for k in ("pd_a", "pd_b", "pd_true"):
            d["sensor"][k] = {"kind": "table", "range_m": [0.0, 1e4], "pd": [0.0, 0.0]}
    d["search"].update(
        zeta=draw(edge), tau=draw(edge), bayes_reward=draw(st.sampled_from(["exact", "single"]))
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "the range cut shapes the results"
        return from_dict(d)


@settings(max_examples=40)
@given(
    sc=extreme(),
    method=st.sampled_from(["possibilistic", "bayes-true", "bayes-mid"]),
)
def test_missions_stay_finite_at_the_limits(sc, method):
    res = fly(sc, method, seed=3, steps=12)
    for c in STEP_COLUMNS:
        if c == "pos_assumed" and method == "possibilistic":  # no single curve: NaN by design
            assert np.all(np.isnan(res.columns[c]))
            continue
        if c == "efficiency":  # NaN exactly while no effort was available (Pd = 0 throughout)
            none = res.columns["effort_available"] == 0.0
            assert np.all(np.isnan(res.columns[c]) == none)
            continue
        assert np.all(np.isfinite(res.columns[c])), c
    col = res.columns  # the accounting of SPEC §11.2 stays a probability, inside its interval
    assert np.all((col["pos"] >= 0) & (col["pos"] <= 1 + 1e-12))
    assert np.all(col["pos_lo"] <= col["pos"] + 1e-12) and np.all(
        col["pos"] <= col["pos_hi"] + 1e-12
    )
    assert np.all(col["pos"] <= col["pos_bound"] + 1e-12)
    assert np.all(np.isfinite(res.belief.state))
    assert np.all((res.belief.state >= 0) & (res.belief.state <= 1))
    if method == "possibilistic":
        assert np.all(np.maximum(res.belief.state[0], res.belief.state[1]) == 1.0)
    assert 0.0 <= res.columns["information"][-1] <= 1.0
    assert np.all(res.columns["ospa_m"] <= sc.ospa.cutoff_m + 1e-9)


@settings(max_examples=30)
@given(sc=extreme(), method=st.sampled_from(["possibilistic", "bayes-true", "bayes-lo"]))
def test_rewards_finite_and_compiled_agrees_with_reference_at_the_limits(sc, method):
    g = world(sc).grid
    rng = np.random.default_rng(0)
    a, b = make_belief(sc, method), make_belief(sc, method)
    if a.state.shape[0] == 1:
        a.state[0] = rng.choice([0.0, 1e-300, 0.3, 1 - 1e-16, 1.0], g.n_cells)
    else:
        v = rng.choice([0.0, 1e-300, 0.4, 1.0], g.n_cells)
        one = rng.random(g.n_cells) < 0.5
        a.state[0] = np.where(one, 1.0, v)
        a.state[1] = np.where(one, v, 1.0)
    b.state[:] = a.state
    ex = rng.uniform(0, g.width_m, 12)
    ey = rng.uniform(0, g.height_m, 12)
    adm = np.ones(12, dtype=bool)
    ra = a.rewards_at(ex, ey, adm)
    rb = reference.rewards(b, ex, ey, adm)
    assert np.all(np.isfinite(ra)) and np.all(np.isfinite(rb))
    np.testing.assert_allclose(ra, rb, rtol=1e-9, atol=1e-12)
