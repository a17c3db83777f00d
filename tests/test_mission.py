import numpy as np
import pytest
from numba import njit

from possearch.config.scenario import from_dict
from possearch.methods import make_belief, method_names
from possearch.mission import fly, place_targets
from possearch.records import STEP_COLUMNS
from possearch.reference import beliefs as reference
from possearch.reference.beliefs import full_information
from possearch.seeding import streams
from possearch.world._tables import Hermite, curve_value, hermite_table
from possearch.world.build import world
from possearch.world.grid import Grid
from possearch.world.sensor import GaussianCurve, gaussian_nodes, gaussian_pd, tabulate
from tests.conftest import small_dict
from tests.helpers import register_oracles

register_oracles(["possibilistic", "bayes-true", "bayes-mid", "bayes-lo", "bayes-hi"])

METHODS = ["possibilistic", "bayes-true", "bayes-mid", "bayes-lo", "bayes-hi"]


def test_all_methods_registered():
    assert set(METHODS) <= set(method_names())


def test_targets_in_corners_distinct_cells(paper):
    t = place_targets(np.random.default_rng(1), paper)
    assert t.shape == (80, 2)
    cells = world(paper).grid.cell_of(t[:, 0], t[:, 1])
    assert len(set(cells.tolist())) == 80
    nw = (t[:, 0] <= 25_000) & (t[:, 1] >= 65_000)
    se = (t[:, 0] >= 75_000) & (t[:, 1] <= 25_000)
    assert nw.sum() == 40 and se.sum() == 40


def test_common_random_numbers_same_targets_for_every_method(small):
    a = fly(small, "possibilistic", seed=3, run=2, steps=2)
    b = fly(small, "bayes-mid", seed=3, run=2, steps=2)
    np.testing.assert_array_equal(a.targets, b.targets)
    c = fly(small, "bayes-mid", seed=3, run=1, steps=2)
    assert not np.array_equal(a.targets, c.targets)


@pytest.mark.parametrize("method", METHODS)
def test_incremental_summaries_match_full_recomputation(small, method):
    res = fly(small, method, seed=11, steps=40)
    b = res.belief
    assert b.information == pytest.approx(full_information(b), abs=1e-12)
    est = np.nonzero(b.presence(b.state) > b.tau)[0]
    assert res.columns["n_estimates"][-1] == est.size
    target_cells = set(world(small).grid.cell_of(res.targets[:, 0], res.targets[:, 1]).tolist())
    tp = len(set(est.tolist()) & target_cells)
    assert res.columns["true_positives"][-1] == tp
    assert res.columns["false_positives"][-1] == est.size - tp
    from possearch.metrics import ospa
    from possearch.reference.metrics import ospa_bruteforce

    centres = world(small).grid.cell_centre(est)
    assert res.columns["ospa_m"][-1] == pytest.approx(
        ospa(centres, res.targets, small.ospa.cutoff_m), rel=1e-12
    )
    if est.size <= 6:
        assert res.columns["ospa_m"][-1] == pytest.approx(
            ospa_bruteforce(centres, res.targets, small.ospa.cutoff_m), rel=1e-9
        )


@pytest.mark.parametrize("method", METHODS)
def test_compiled_and_numpy_reference_fly_the_same_mission(small, method):
    # the oracle belief runs the NumPy reference functions; same streams (same planner,
    # same canonical sensing key), so the same mission up to rounding in the sums
    from possearch.mission import run_mission
    from possearch.seeding import streams

    ra = fly(small, method, seed=5, steps=40)
    s = streams(5, 0, method)
    targets = place_targets(s.targets, small)
    rb = run_mission(small, method + "-oracle", targets, s.sensing, steps=40)
    for c in STEP_COLUMNS:
        if c == "information":
            np.testing.assert_allclose(ra.columns[c], rb.columns[c], rtol=0, atol=1e-12)
        else:
            np.testing.assert_array_equal(ra.columns[c], rb.columns[c], err_msg=c)
    np.testing.assert_allclose(ra.belief.state, rb.belief.state, rtol=0, atol=1e-12)


def test_kernel_rewards_match_numpy_rewards(small):
    rng = np.random.default_rng(0)
    g: Grid = world(small).grid
    for method in METHODS:
        fast = make_belief(small, method)
        slow = make_belief(small, method)
        # a random but valid state
        if fast.state.shape[0] == 1:
            fast.state[0] = rng.random(g.n_cells)
        else:
            pi = rng.random(g.n_cells)
            one = rng.random(g.n_cells) < 0.5
            fast.state[0] = np.where(one, 1.0, pi)
            fast.state[1] = np.where(one, pi, 1.0)
        slow.state[:] = fast.state
        ex = rng.uniform(0, g.width_m, 30)
        ey = rng.uniform(0, g.height_m, 30)
        adm = rng.random(30) < 0.8
        a = fast.rewards_at(ex, ey, adm)
        b = reference.rewards(slow, ex, ey, adm)
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-15, err_msg=method)
        assert np.all(a[~adm] == 0)


@njit
def _evaluate(form, ta, tb, r):
    out = np.empty_like(r)
    for i in range(r.size):
        out[i] = curve_value(form, ta, tb, r[i])
    return out


def test_hermite_table_reproduces_eq18_to_rounding():
    c = GaussianCurve(3000.0, 800.0)
    table = tabulate(c, 10_000.0)
    assert isinstance(table.form, Hermite) and table.form.h == 800.0 / 500
    r = np.random.default_rng(0).uniform(0, 10_000, 20_000)
    # bound of the docstring: 1.4/384 (h/sigma)^4 = 5.8e-14, plus rounding
    got = _evaluate(table.form, table.ta, table.tb, r)
    assert np.max(np.abs(got - gaussian_pd(r, 3000.0, 800.0))) < 1e-13
    # the one table builder: a two-function table holds each function's nodes exactly
    form, t = hermite_table([gaussian_nodes(c), gaussian_nodes(c)], 1.6, 10_000.0)
    np.testing.assert_array_equal(t[:, 0], t[:, 2])
    np.testing.assert_array_equal(t[:, 0], gaussian_pd(np.arange(t.shape[0]) * 1.6, 3000, 800))


def test_cubic_form_is_the_hermite_interpolant_to_a_few_ulps():
    # fast_table restates each Hermite interval as its cubic in Horner form, read with
    # d * (1/h): the same polynomial, so the two agree to rounding (1e-15 absolute on values
    # <= 1), at nodes, mid-nodes, random ranges and beyond the last node (clamped alike);
    # a Mix of two Hermite curves becomes a Mix of two Cubics with the same weight
    from possearch.world._tables import Cubic, Mix, fast_table
    from possearch.world.sensor import EnvelopeCurve

    c = GaussianCurve(875.0, 230.0)
    table = tabulate(c, 2500.0)
    fast = fast_table(table)
    assert isinstance(fast.form, Cubic) and fast.ta.shape == (table.ta.shape[0] - 1, 4)
    h = table.form.h
    nodes = np.arange(table.ta.shape[0]) * h
    r = np.concatenate([nodes, nodes[:-1] + h / 2, [0.0, 2500.0, 2600.0, 1e6],
                        np.random.default_rng(2).uniform(0, 2500, 20_000)])  # fmt: skip
    slow = _evaluate(table.form, table.ta, table.tb, r)
    got = _evaluate(fast.form, fast.ta, fast.tb, r)
    assert np.max(np.abs(got - slow)) < 1e-15
    band = tabulate(EnvelopeCurve(c, GaussianCurve(700.0, 300.0), "min"), 2500.0)
    fb = fast_table(band)
    assert isinstance(fb.form, Mix) and isinstance(fb.form.a, Cubic) and fb.form.w == 0.0
    got = _evaluate(fb.form, fb.ta, fb.tb, r)
    assert np.max(np.abs(got - _evaluate(band.form, band.ta, band.tb, r))) < 1e-15
    inside = r <= 2500.0  # beyond the table's last node both forms hold its value
    want = np.minimum(gaussian_pd(r, 875.0, 230.0), gaussian_pd(r, 700.0, 300.0))
    assert np.max(np.abs(got - want)[inside]) < 1e-13


def test_lower_part_is_the_envelope_to_the_last_bit_where_one_curve_is_below():
    # possibilistic-drift's rewards read the band's lower curve; where one part is below the
    # other on the whole range, that part alone gives the same values bit for bit (checked at
    # every node of both tables, mid-nodes, the range's end and random ranges); curves that
    # cross, an upper envelope or a mixture keep their Mix
    from possearch.world._tables import Cubic, Mix, fast_table, lower_part
    from possearch.world.sensor import EnvelopeCurve

    r_max = 2500.0
    for a, b, below in (
        (GaussianCurve(750.0, 200.0), GaussianCurve(2000.0, 500.0), "a"),
        (GaussianCurve(2000.0, 500.0), GaussianCurve(750.0, 200.0), "b"),
    ):
        band = fast_table(tabulate(EnvelopeCurve(a, b, "min"), r_max))
        one = lower_part(band, r_max)
        assert isinstance(one.form, Cubic)
        assert one.form == (band.form.a if below == "a" else band.form.b)
        nodes = np.concatenate(
            [
                np.arange(band.ta.shape[0] + 1) / band.form.a.inv_h,
                np.arange(band.tb.shape[0] + 1) / band.form.b.inv_h,
            ]
        )
        r = np.concatenate([nodes, nodes + 0.2, [0.0, r_max],
                            np.random.default_rng(5).uniform(0, r_max, 20_000)])  # fmt: skip
        r = r[r <= r_max]
        want = _evaluate(band.form, band.ta, band.tb, r)
        got = _evaluate(one.form, one.ta, one.tb, r)
        assert got.tobytes() == want.tobytes()
    # (750 - d) / 200 = (900 - d) / 600 at d = 675 m: the lower part changes there
    crossing = fast_table(
        tabulate(
            EnvelopeCurve(GaussianCurve(750.0, 200.0), GaussianCurve(900.0, 600.0), "min"), r_max
        )
    )
    assert lower_part(crossing, r_max) is crossing and isinstance(crossing.form, Mix)
    upper = fast_table(
        tabulate(
            EnvelopeCurve(GaussianCurve(750.0, 200.0), GaussianCurve(2000.0, 500.0), "max"), r_max
        )
    )
    assert isinstance(upper.form, Mix) and upper.form.w == 1.0
    assert lower_part(upper, r_max) is upper


def test_member_sums_equal_bincount_to_the_last_bit():
    from possearch.belief._particles import member_sums
    from possearch.world._tables import fast_table

    rng = np.random.default_rng(3)
    w = rng.random(10_007) * 10.0 ** rng.integers(-12, 2, 10_007)
    member = np.sort(rng.integers(0, 9, w.size))
    got = member_sums(w, member, 9)
    want = np.bincount(member, weights=w, minlength=9)
    assert got.tobytes() == want.tobytes()
    # member_detections gives the same totals in its pass over the particles (members
    # contiguous), with live poses or none, and the same detections whether asked or not
    from possearch.belief._particles import NO_TOTALS, member_detections
    from possearch.config.load import load_config
    from possearch.world.build import world

    g = world(load_config("drift-piw")).grid
    pos = rng.uniform(0.0, 20_000.0, (w.size, 2))
    cells = np.where(rng.random(w.size) < 0.9, rng.integers(0, g.n_cells, w.size), -1)
    table = fast_table(tabulate(GaussianCurve(750.0, 200.0), 2500.0))
    xs, ys = rng.uniform(0, 20_000.0, 7), rng.uniform(0, 20_000.0, 7)
    for live in (np.ones(7, dtype=bool), np.zeros(7, dtype=bool)):
        totals = np.zeros(9)
        args = (w, pos, cells, member, 9, xs, ys, live, g.form, 2500.0, 0.0, *table)
        a = member_detections(*args, totals)
        assert totals.tobytes() == want.tobytes()
        assert a.tobytes() == member_detections(*args, NO_TOTALS).tobytes()


def test_user_callable_curve_is_sampled_for_the_compiled_path():
    # any callable runs compiled: sampled at 100 001 ranges, linear in between; for a smooth
    # curve the error is at most h^2/8 max|D''| = (0.1 m)^2/8 * 1/2000^2 ~ 3e-10
    fn = lambda r: np.exp(-np.asarray(r) / 2000.0)  # noqa: E731
    table = tabulate(fn, 10_000.0)
    r = np.random.default_rng(1).uniform(0, 10_000, 5000)
    assert np.max(np.abs(_evaluate(table.form, table.ta, table.tb, r) - fn(r))) < 1e-9


def test_same_seed_same_mission_and_different_seed_differs(small):
    a = fly(small, "possibilistic", seed=9, steps=30)
    b = fly(small, "possibilistic", seed=9, steps=30)
    c = fly(small, "possibilistic", seed=10, steps=30)
    for col in STEP_COLUMNS:
        np.testing.assert_array_equal(a.columns[col], b.columns[col])
    assert not np.array_equal(a.columns["ospa_m"], c.columns["ospa_m"])


def test_stopping_rule_stops_early(small):
    res = fly(small, "bayes-true", seed=1, steps=40, stop_epsilon=1e3)
    assert res.n_steps == 1  # any gain is below 1000 bits


def test_start_jitter_has_its_own_stream(small):
    d = small_dict()
    d["drone"].update(start_jitter_m=500.0, start_jitter_deg=10.0, start_y_m=3000.0)
    sc = from_dict(d)
    a = fly(sc, "possibilistic", seed=2, run=0, steps=1)
    b = fly(sc, "bayes-true", seed=2, run=0, steps=1)
    assert (a.start.x, a.start.y, a.start.theta) == (b.start.x, b.start.y, b.start.theta)
    assert a.start.x != 10_000.0
    # the jitter stream is independent of the target stream: same targets as without it
    np.testing.assert_array_equal(a.targets, fly(small, "possibilistic", 2, 0, 1).targets)


def test_scan_interval_gives_several_scans_per_action(small):
    d = small_dict()
    d["drone"]["scan_interval_s"] = 30.0
    sc = from_dict(d)
    res = fly(sc, "bayes-true", seed=4, steps=5)
    # 60 s actions scan at 30, 60; 120 s ones at 30, 60, 90, 120
    assert len(res.path) - 1 == sum(int(dur // 30) for dur in res.columns["duration_s"])


def test_excursions_outside_a_tight_area_come_back(small):
    # 20 km x 18 km with a 2.9 km turn radius: at times no action keeps every scan inside
    # S; the fallback (end pose nearest the centre) must bring the drone back (SPEC §5)
    res = fly(small, "bayes-true", seed=8, steps=40)
    inside = world(small).grid.contains(res.columns["x_m"], res.columns["y_m"])
    assert inside[-1] or inside[-2]
    leg = small.drone.speed_mps * max(small.drone.durations_s)
    cx, cy = world(small).grid.centre
    far = np.hypot(res.columns["x_m"] - cx, res.columns["y_m"] - cy)
    assert far.max() < np.hypot(cx, cy) + leg


def test_streams_are_distinct_per_method_and_run():
    a = streams(1, 0, "possibilistic").sensing.random(3)
    b = streams(1, 0, "bayes-true").sensing.random(3)
    c = streams(1, 1, "possibilistic").sensing.random(3)
    assert not np.array_equal(a, b) and not np.array_equal(a, c)


def test_kernel_table_interpolation_matches_numpy_interp():
    from possearch.world.sensor import TableCurve

    t = np.array([[0.0, 1.0], [1000.0, 0.7], [2500.0, 0.2], [6000.0, 0.0]])
    table = tabulate(TableCurve(tuple(t[:, 0]), tuple(t[:, 1])), 6000.0)
    r = np.concatenate(
        [
            [-5.0, 0.0, 1000.0, 2500.0, 6000.0, 9000.0],
            np.random.default_rng(0).uniform(0, 7000, 500),
        ]
    )
    got = _evaluate(table.form, table.ta, table.tb, r)
    np.testing.assert_allclose(got, np.interp(r, t[:, 0], t[:, 1]), rtol=0, atol=1e-15)


def test_table_curves_run_compiled_and_match_numpy():
    d = small_dict()
    d["sensor"]["pd_true"] = {
        "kind": "table",
        "range_m": [0.0, 1000.0, 2000.0, 4000.0],
        "pd": [0.95, 0.7, 0.1, 0.0],
    }
    d["sensor"]["pd_a"] = {
        "kind": "table",
        "range_m": [0.0, 1000.0, 2000.0, 4000.0],
        "pd": [0.9, 0.5, 0.05, 0.0],
    }
    sc = from_dict(d)
    from possearch.mission import run_mission
    from possearch.seeding import streams

    for method in METHODS:
        ra = fly(sc, method, seed=5, steps=25)
        s = streams(5, 0, method)
        rb = run_mission(sc, method + "-oracle", place_targets(s.targets, sc), s.sensing, steps=25)
        np.testing.assert_array_equal(ra.columns["turn_rate_rad_s"], rb.columns["turn_rate_rad_s"])
        np.testing.assert_allclose(ra.columns["ospa_m"], rb.columns["ospa_m"], rtol=1e-12)
