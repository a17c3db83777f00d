"""Robust possibilistic maps (issue 13, SPEC §10.8) and the checking reward."""

from __future__ import annotations

import math

import numpy as np
import pytest

from possearch.belief import BayesMap, PossibilisticMap
from possearch.belief.profile import ProfileMap, SharedMap
from possearch.config.scenario import from_dict
from possearch.mission import fly
from possearch.reference import beliefs as oracle
from possearch.world.grid import Grid
from possearch.world.sensor import Band, GaussianCurve, TableCurve
from possearch.world.sensor import SensorKnowledge as Know
from tests.conftest import small_dict

A = GaussianCurve(1200.0, 320.0)
B = GaussianCurve(3200.0, 800.0)
RANGE = 4000.0
#: the small scenario's 4 km range cuts curves above the lower one (warned; expected here)
pytestmark = pytest.mark.filterwarnings("ignore:the true curve")


def _profile(cls=ProfileMap, band=None, fa=(0.01, 0.01), n=1, family="mixture", points=5,
             reward="hypothesis", curves=(A, B), model="combined", **kw):  # fmt: skip
    grid = Grid(n, 1, 1.0) if isinstance(n, int) else n
    know = Know(band or Band.from_pair(A, B), fa[0], fa[1], model, RANGE, 0.0)
    return cls(grid, know, 0.8, 0.8, None, family, points, 3, curves, reward, **kw)


def _scan(belief, cells, ranges, reports, reference=False):
    cells = np.asarray(cells, dtype=np.int64)
    ranges = np.asarray(ranges, dtype=np.float64)
    reports = np.asarray(reports, dtype=bool)
    if reference:
        oracle.update(belief, cells, ranges, reports)
    else:
        belief.update(cells, ranges, reports)


def _mix(t, d):
    lo = min(A(np.array([d]))[0], B(np.array([d]))[0])
    hi = max(A(np.array([d]))[0], B(np.array([d]))[0])
    return lo + t * (hi - lo)


@pytest.mark.parametrize("reference", [False, True])
def test_one_cell_report_then_miss_by_hand(reference):
    """L1(t) = log q_t(d1) + log(1 - q_t(d2)), L0 = log F + log(1 - F); Pi from max_t."""
    f = 0.01
    for d1, d2 in ((500.0, 2500.0), (1800.0, 900.0), (3500.0, 3900.0)):
        b = _profile()
        _scan(b, [0], [d1], [True], reference)
        q = [_mix(t, d1) + f * (1 - _mix(t, d1)) for t in np.linspace(0, 1, 5)]
        lam = max(q) / f
        assert b.state[-2, 0] == pytest.approx(min(1.0, lam), rel=1e-9)
        assert b.state[-1, 0] == pytest.approx(min(1.0, 1 / lam), rel=1e-9)
        _scan(b, [0], [d2], [False], reference)
        q2 = [_mix(t, d2) + f * (1 - _mix(t, d2)) for t in np.linspace(0, 1, 5)]
        lam = max(a * (1 - c) for a, c in zip(q, q2, strict=True)) / (f * (1 - f))
        assert b.state[-2, 0] == pytest.approx(min(1.0, lam), rel=1e-9)
        assert b.state[-1, 0] == pytest.approx(min(1.0, 1 / lam), rel=1e-9)
        # never more confident than the paper's per-scan maxima (eqs. 10-13)
        p = PossibilisticMap(1, Know(Band.from_pair(A, B), f, f, "combined", RANGE), 0.8, 0.8)
        p.update(np.array([0]), np.array([d1]), np.array([True]))
        p.update(np.array([0]), np.array([d2]), np.array([False]))
        assert abs(b.state[-2, 0] - b.state[-1, 0]) <= abs(p.state[0, 0] - p.state[1, 0]) + 1e-12


def test_zero_width_band_reduces_to_bayes_odds():
    """lo = hi = the true curve: Lambda is the Bayes odds P / (1 - P) after the same scans."""
    rng = np.random.default_rng(5)
    n = 30
    for curve in (A, TableCurve((0.0, 1000.0, 2500.0, 4000.0), (0.95, 0.7, 0.2, 0.0))):
        band = Band.from_pair(curve, curve)
        curves = (curve, curve) if isinstance(curve, GaussianCurve) else None
        prof = _profile(band=band, n=n, curves=curves)
        bayes = BayesMap(
            Grid(n, 1, 1.0), Know(None, 0.01, 0.01, "combined", RANGE), curve, 0.8, 0.8, "exact"
        )
        for _ in range(40):
            cells = np.sort(rng.choice(n, 12, replace=False))
            ranges = rng.uniform(0, RANGE, 12)
            reports = rng.random(12) < 0.3
            prof.update(cells, ranges, reports)
            bayes.update(cells, ranges, reports)
        nk = prof.nk
        lam = np.exp(prof.state[0] - prof.state[nk])  # one member: every row is alike
        p = bayes.state[0]
        # compared as probabilities: Bayes stores P, whose 1 - P loses digits near 1
        # (odds of 1e7 carry a relative rounding error of 1e-9 in P / (1 - P))
        np.testing.assert_allclose(lam / (1 + lam), p, rtol=1e-9)
        odds = np.where(p < 0.5, p / (1 - p), 1.0)
        np.testing.assert_allclose(np.where(p < 0.5, prof.state[-2], 1.0), odds, rtol=1e-9)
        assert np.all((prof.state[-2] == 1.0) == (lam >= 1.0))


def test_shared_equals_profile_when_one_cell_has_been_observed():
    for reports in ([True, False, False], [False, False, True, True]):
        prof, shared = _profile(n=6), _profile(SharedMap, n=6)
        for i, z in enumerate(reports):
            for b in (prof, shared):
                _scan(b, [2], [400.0 + 700.0 * i], [z])
        np.testing.assert_allclose(shared.state[-2:], prof.state[-2:], rtol=1e-12, atol=1e-300)
        assert shared.n_estimates == prof.n_estimates
        assert shared.information == pytest.approx(prof.information, rel=1e-12)


def test_shared_couples_cells_through_the_band_position():
    """Evidence that the sensor is weak (misses at short range where targets were
    confirmed) lowers, for another cell, the possibility of a strong curve."""
    shared = _profile(SharedMap, n=3, points=11)
    for _ in range(8):  # cell 0: reports at long range, only a strong curve explains them
        _scan(shared, [0], [3000.0], [True])
    poss = shared.band_possibility()
    assert poss[-1] == 1.0 and poss[0] < 1e-3  # upper curve possible, lower nearly excluded
    # one miss at 1.5 km now weighs like a miss under the strong curve for cell 1
    before = shared.state[-2:, 1].copy()
    _scan(shared, [1], [1500.0], [False])
    prof = _profile(n=3, points=11)
    _scan(prof, [1], [1500.0], [False])
    assert shared.state[-2, 1] < prof.state[-2, 1] and before[0] == 1.0


@pytest.mark.parametrize("fa", [(0.0, 0.0), (1.0, 1.0), (0.0, 0.02)])
@pytest.mark.parametrize("pd", [(1.0, 1.0), (0.0, 0.0), (1.0, 0.0)])
@pytest.mark.parametrize("cls", [ProfileMap, SharedMap])
def test_no_nan_at_the_limits(fa, pd, cls):
    curve = TableCurve((0.0, RANGE), pd)
    b = _profile(cls, band=Band.from_pair(curve, curve), fa=fa, n=4, curves=None)
    rng = np.random.default_rng(1)
    for _ in range(20):
        cells = np.array([0, 1, 2, 3])
        _scan(b, cells, rng.uniform(0, RANGE, 4), rng.random(4) < 0.5)
        r = b.rewards_at(np.array([0.0, 1.0]), np.array([0.0, 0.0]), np.array([True, True]))
        assert np.all(np.isfinite(r))
    for row in (-2, -1):
        assert np.all(np.isfinite(b.state[row])) and np.all(
            (b.state[row] >= 0) & (b.state[row] <= 1)
        )
    assert max(b.state[-2].max(), b.state[-1].max()) == 1.0


def _history(b, rng, n_cells, scans=25):
    for _ in range(scans):
        cells = np.sort(rng.choice(n_cells, 15, replace=False))
        b.update(cells, rng.uniform(0, RANGE, 15), rng.random(15) < 0.25)


@pytest.mark.parametrize("family", ["mixture", "parameters"])
@pytest.mark.parametrize("reward", ["hypothesis", "checking"])
@pytest.mark.parametrize("cls", [ProfileMap, SharedMap])
@pytest.mark.parametrize("fa", [(0.01, 0.01), (0.005, 0.02)])
def test_compiled_rewards_and_updates_equal_the_numpy_reference(family, reward, cls, fa):
    grid = Grid(12, 10, 500.0)
    b = _profile(cls, n=grid, family=family, reward=reward, fa=fa)
    table = b.form[0].loglik is not None
    assert table == (fa[0] == fa[1])  # the log-likelihood table only for a precise F
    rng = np.random.default_rng(3)
    _history(b, rng, grid.n_cells)
    ex = rng.uniform(0, grid.width_m, 18)
    ey = rng.uniform(0, grid.height_m, 18)
    adm = rng.random(18) < 0.9
    np.testing.assert_allclose(b.rewards_at(ex, ey, adm), oracle.rewards(b, ex, ey, adm),
                               rtol=1e-8, atol=1e-12)  # fmt: skip
    a = b.copy()
    assert a.state.flags.f_contiguous
    cells = np.sort(rng.choice(grid.n_cells, 40, replace=False))
    ranges, rep = rng.uniform(0, RANGE, 40), rng.random(40) < 0.3
    a.update(cells, ranges, rep)
    oracle.update(b, cells, ranges, rep)
    finite = np.isfinite(b.state)
    assert np.array_equal(finite, np.isfinite(a.state))
    np.testing.assert_allclose(a.state[finite], b.state[finite], rtol=1e-9, atol=1e-9)
    assert a.n_estimates == b.n_estimates
    assert a.information == pytest.approx(oracle.full_information(b), rel=1e-9)


def test_checking_reward_of_the_paper_maps_by_hand():
    f = 0.01
    band = Band.from_pair(A, B)
    p = PossibilisticMap(1, Know(band, f, f, "combined", RANGE), 0.8, 0.8, reward="checking")
    pi0 = 0.02
    p.state[:, 0] = (1.0, pi0)  # believed present
    d = 300.0  # short range: even the lower curve detects, so a miss would refute presence
    lo, hi = (float(v[0]) for v in band.bounds(np.array([d])))
    lo, hi = lo + f * (1 - lo), hi + f * (1 - hi)
    m = max(1 - lo, hi)
    d1, d0 = hi / m, (1 - lo) / m
    f1, f0 = f / max(1 - f, f), (1 - f) / max(1 - f, f)
    n = 1.0 - pi0
    a1, a0 = d1 * 1.0, f1 * pi0
    b1, b0 = d0 * 1.0, f0 * pi0
    m1, m0 = max(a1, a0), max(b1, b0)
    want = (m1 * abs((a1 - a0) / m1 - n) + m0 * abs((b1 - b0) / m0 - n)) / (m1 + m0)
    at = (np.array([0.5 + d]), np.array([0.5]), np.array([True]))  # the cell's centre + d
    got = p.rewards_at(*at)[0]
    assert got == pytest.approx(want, rel=1e-12) and got > 1e-3
    # the miss branch is what the checking reward adds: with it alone the gain is larger
    # than the report branch's (which confirms a belief already held)
    assert m0 * abs((b1 - b0) / m0 - n) > m1 * abs((a1 - a0) / m1 - n)


def _small(**search):
    d = small_dict()
    d["search"].update(search)
    return from_dict(d)


@pytest.mark.parametrize("method", ["possibilistic-profile", "possibilistic-shared"])
def test_missions_fly_and_are_reproducible(method):
    sc = _small(poss_reward="checking")
    a, b = fly(sc, method, 4, 1, 15), fly(sc, method, 4, 1, 15)
    for c in a.columns:
        assert a.columns[c].tobytes() == b.columns[c].tobytes()
    assert a.n_steps == 15


@pytest.mark.slow
@pytest.mark.parametrize("t_true", [0.3, 0.7])
def test_band_possibility_concentrates_near_the_true_position(t_true):
    """Eight 150-step missions of -shared, true curve member t (mixture family, assumed by the
    searcher too), a sensor
    without position noise (each report in its target's cell, as the cell model assumes):
    the most possible band position is within 0.15 of t in at least 7 of 8 (the tolerance).

    With the preset's noise (100 m, 1 deg) the mode sits lower (0.2 for t = 0.3, 0.5 for
    0.7, measured): a report that lands in the next cell is, for the cell model, a miss of
    the target's cell plus a false alarm, so the sensor looks weaker than it is (README).
    """
    d = small_dict()
    d["sensor"].update(band_position=t_true, sigma_range_m=0.0, sigma_bearing_deg=0.0)
    d["sensor"]["false_alarm"] = 0.001
    d["search"]["profile_family"] = "mixture"  # the simulator's family
    d["targets"].update(count=20)
    sc = from_dict(d)
    modes = []
    for seed in range(8):
        res = fly(sc, "possibilistic-shared", seed, 0, 150, stop_epsilon=0.0)
        poss = res.belief.band_possibility()
        assert math.isclose(poss.max(), 1.0) and np.all((poss >= 0) & (poss <= 1))
        modes.append(float(res.belief.ts[int(np.argmax(poss))]))
    hits = sum(abs(t - t_true) <= 0.15 + 1e-12 for t in modes)
    assert hits >= 7, modes


def test_run_writes_the_band_possibility_of_shared(tmp_path):
    from tests.helpers import cli, write_small

    cfg = write_small(tmp_path / "s.toml")
    out = tmp_path / "run"
    r = cli("run", "--config", str(cfg), "--method", "possibilistic-shared", "--steps", "6",
            "--out", str(out), "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    rows = (out / "band_possibility.csv").read_text().splitlines()
    assert rows[0].startswith("k,t=0,") and len(rows) == 7
    values = np.array([[float(v) for v in row.split(",")[1:]] for row in rows[1:]])
    assert values.shape[1] == 21 and np.allclose(values.max(axis=1), 1.0)
    assert (out / "band_possibility.png").stat().st_size > 5_000


# -- the shared map's refresh visits only what it has seen (issue 26) ---------------------------
def test_add_ones_rounds_as_the_loop_of_additions_does():
    from possearch.belief._profile_kernels import add_ones

    rng = np.random.default_rng(11)
    starts = [0.0, 0.3, 1.0, 2.5, 1023.75, 2047.9999999999998, 4095.123456789, 1e6 + 0.1]
    starts += list(rng.uniform(0, 5000, 40)) + list(2.0 ** rng.integers(1, 14, 20) - rng.random(20))
    for s in starts:
        for n in (0, 1, 2, 3, 7, 100, 1500, int(rng.integers(0, 9000))):
            loop = float(s)
            for _ in range(n):
                loop += 1.0
            assert add_ones(float(s), n) == loop, (s, n)  # bit for bit, not approximately


def _full_refresh(b):
    """The refresh as a loop over every active cell, in cell order (the definition of SPEC
    §10.8 before issue 26): S, then each cell's W, Pi1, Pi0, and the sums."""
    nk, nf = b.nk, b.n_f
    st = b.state.copy()
    cells = np.flatnonzero(b.grid.active)
    finite, n_inf = [0.0] * nk, [0] * nk
    for c in cells:
        for k in range(nk):
            m = max(st[k, c], st[nk + k % nf, c])
            if m == -math.inf:
                n_inf[k] += 1
            else:
                finite[k] += m
    u, n_est, w_all = 0.0, 0, np.zeros((nk, b.n_cells))
    for c in cells:
        a1 = a0 = -math.inf
        for k in range(nk):
            l1, l0 = st[k, c], st[nk + k % nf, c]
            m = max(l1, l0)
            own = 1 if m == -math.inf else 0
            w = -math.inf if n_inf[k] - own > 0 else finite[k] - (m if not own else 0.0)
            w_all[k, c] = w
            a1, a0 = max(a1, w + l1), max(a0, w + l0)
        top = max(a1, a0)
        p1, p0 = (1.0, 1.0) if top == -math.inf else (math.exp(a1 - top), math.exp(a0 - top))
        st[-2, c], st[-1, c] = p1, p0
        u += 1.0 - abs(p1 - p0)
        n_est += (p1 - p0) > b.tau
    return st, u, n_est, w_all


@pytest.mark.parametrize("prior", [False, True])
@pytest.mark.parametrize("fa", [(0.01, 0.01), (0.0, 0.02), (0.0, 0.0)])
def test_shared_refresh_equals_the_loop_over_every_cell_bit_for_bit(prior, fa):
    """Visiting only the cells seen gives every value of the loop over every active cell,
    bit for bit (so results stay byte-identical), with impossible positions (F = 0 and a
    report) and with a prior, where every cell is informative from the start."""
    active = np.ones(600, dtype=bool)
    active[::7] = False  # inactive cells interleaved: the order runs over active cells only
    grid = Grid(30, 20, 500.0, mask=active.reshape(20, 30))
    p = None
    if prior:
        rng0 = np.random.default_rng(2)
        lo = rng0.uniform(0.0, 0.3, grid.n_cells)
        p = (lo, lo + rng0.uniform(0.0, 0.5, grid.n_cells))
    know = Know(Band.from_pair(A, B), fa[0], fa[1], "combined", RANGE, 0.0)
    b = SharedMap(grid, know, 0.3, 0.8, p, "mixture", 7, 3, (A, B))
    rng = np.random.default_rng(4)
    act = np.flatnonzero(grid.active)
    for step in range(25):
        centre = rng.integers(0, act.size - 40)
        cells = np.sort(rng.choice(act[centre : centre + 40], 15, replace=False))
        b.update(cells, rng.uniform(0, RANGE, 15), rng.random(15) < 0.2)
        want, u, n_est, w = _full_refresh(b)
        assert np.array_equal(b.state[-2:], want[-2:], equal_nan=True), step
        assert b.u_sum == u and b.n_estimates == n_est
        act_state = b.state[:, grid.active]
        assert np.array_equal(b.evidence(act_state), w[:, grid.active])  # W as kernels read it
        assert np.array_equal(b.estimate_mask, b.is_estimate(b.state) & grid.active)
    if not prior:  # only the seen cells were visited: the rest hold the initial state
        assert b._touched.size < act.size
        unseen = np.setdiff1d(act, b._touched)
        assert np.all(b.state[:, unseen][: 2 * b.nk + b.n_f] == 0.0)
        assert np.all(b.state[-2:, unseen] == 1.0)


def test_a_shared_copy_is_independent_of_its_original():
    grid = Grid(12, 10, 500.0)
    b = _profile(SharedMap, n=grid)
    rng = np.random.default_rng(8)
    _history(b, rng, grid.n_cells, scans=5)
    ex, ey, adm = np.array([1000.0, 4000.0]), np.array([1000.0, 3000.0]), np.ones(2, bool)
    before, coupling = b.rewards_at(ex, ey, adm), b.coupling.copy()
    state = b.state.copy()
    a = b.copy()
    _history(a, rng, grid.n_cells, scans=5)
    assert not np.array_equal(a.coupling, coupling)
    assert np.array_equal(b.coupling, coupling) and np.array_equal(b.state, state)
    assert np.array_equal(b.rewards_at(ex, ey, adm), before)
    c = b.compiled()
    c.form.coupling[:] = 0.0  # a driver's copy: the belief's own coupling is untouched
    assert np.array_equal(b.coupling, coupling)
