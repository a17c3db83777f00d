"""Search theory's accounting (SPEC §11.2, issue 21): POD and POS by hand, the water-filling
bound against a general solver, the uniform closed form, the sweep width of a definite-range
sensor in closed form and of a straight track against numerical integration, the POS
interval on flown paths, the compiled incremental step columns against the NumPy oracle
(:func:`pos_along`), the simulator's detections against POS over 200 runs, the first
detections against the count, and the columns through the store and the report."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize

from possearch.accounting import (
    Allocation,
    detection_probability,
    disk_effort,
    effort,
    normalised_prior,
    pos_along,
    sweep_width,
    uniform_bound,
)
from possearch.mission import fly
from possearch.world.build import world
from possearch.world.grid import Grid


def test_pod_and_pos_of_two_scans_by_hand():
    # three cells in a row (1 km cells, centres 500, 1500, 2500 m); Pd = 0.8 within 600 m,
    # 0.3 within 1200 m, 0 beyond (a table curve would interpolate: use a step callable)
    def pd(d):
        d = np.asarray(d)
        return np.where(d <= 600.0, 0.8, np.where(d <= 1200.0, 0.3, 0.0))

    g = Grid(3, 1, 1000.0)
    q = normalised_prior(np.array([0.2, 0.2, 0.6]), g.active)  # q = (0.2, 0.2, 0.6)
    scans = np.array([[500.0, 500.0], [1500.0, 500.0]])
    pos, area, _ = pos_along(g, q, pd, scans, max_range_m=1200.0)
    # scan 1 at cell 0's centre: cell 0 at 0 m (0.8), cell 1 at 1000 m (0.3), cell 2 out
    #   POS = 0.2 * 0.8 + 0.2 * 0.3 = 0.22
    # scan 2 at cell 1's centre: cell 0 (0.3), cell 1 (0.8), cell 2 (0.3)
    #   POD0 = 1 - 0.2 * 0.7 = 0.86, POD1 = 1 - 0.7 * 0.2 = 0.86, POD2 = 0.3
    #   POS = 0.2 * 0.86 + 0.2 * 0.86 + 0.6 * 0.3 = 0.524
    np.testing.assert_allclose(pos, [0.22, 0.524], rtol=0, atol=1e-12)
    # effort: -ln(0.2) - ln(0.7) after scan 1; twice that plus -ln(0.7) after scan 2
    z1 = -math.log(0.2) - math.log(0.7)
    np.testing.assert_allclose(area, [z1, 2 * z1 - math.log(0.7)], rtol=1e-12)
    np.testing.assert_allclose(detection_probability(effort(0.3)), 0.3, rtol=1e-12)


def _solver_bound(q: np.ndarray, total: float) -> float:
    """The bound by a general constrained solver (SLSQP): max sum q (1 - e^-z), sum z = Z."""
    n = q.size
    res = minimize(
        lambda z: -np.sum(q * -np.expm1(-z)),
        np.full(n, total / n),
        jac=lambda z: -q * np.exp(-z),
        bounds=[(0.0, None)] * n,
        constraints=[
            {"type": "eq", "fun": lambda z: np.sum(z) - total, "jac": lambda z: np.ones(n)}
        ],  # fmt: skip
        method="SLSQP",
        options={"ftol": 1e-15, "maxiter": 1000},
    )
    assert res.success, res.message
    return float(-res.fun)


def test_water_filling_equals_a_general_solver_on_100_random_priors():
    rng = np.random.default_rng(0)
    for case in range(100):
        n = int(rng.integers(2, 12))
        q = rng.dirichlet(np.full(n, 0.5))
        total = float(rng.uniform(0.01, 3.0 * n))
        a = Allocation.of(q)
        got = a.bound(total)
        assert got == pytest.approx(_solver_bound(q, total), abs=1e-9), case
        z = a.allocation(total)
        assert z.sum() == pytest.approx(total, rel=1e-12)  # the whole effort is spent
        assert got == pytest.approx(float(np.sum(a.q * -np.expm1(-z))), abs=1e-12)


def test_the_uniform_prior_closed_form():
    for n, total in ((1, 0.5), (9000, 37.0), (72, 500.0)):
        a = Allocation.of(np.full(n, 1.0 / n))
        assert a.bound(total) == pytest.approx(uniform_bound(total, n), rel=1e-12)
        assert uniform_bound(total, n) == pytest.approx(1.0 - math.exp(-total / n), rel=1e-12)
    assert uniform_bound(0.0, 10) == 0.0 and Allocation.of(np.ones(3) / 3).bound(0.0) == 0.0


@pytest.mark.parametrize("spacing", [400.0, 1000.0, 1800.0])
def test_sweep_width_of_a_definite_range_sensor_in_closed_form(spacing):
    # D = 1 within R: a target at offset x is seen iff a scan falls on its chord of length
    # 2 sqrt(R^2 - x^2), so l(x) = min(1, chord / s) and, with x0 = sqrt(R^2 - s^2 / 4),
    # W = 2 [x0 + (2 / s) int_x0^R sqrt(R^2 - x^2) dx]
    r = 1000.0
    x0 = math.sqrt(max(0.0, r * r - spacing * spacing / 4.0))

    def prim(x):
        return 0.5 * (x * math.sqrt(r * r - x * x) + r * r * math.asin(x / r))

    want = 2.0 * (x0 + (2.0 / spacing) * (prim(r) - prim(x0)))
    got = sweep_width(lambda d: np.ones(np.shape(d)), spacing, r, phases=4096)
    assert got == pytest.approx(want, rel=2e-3)
    assert got <= 2.0 * r + 1e-9  # no sensor sweeps wider than its diameter


def test_disk_effort_of_a_definite_range_counts_the_cells():
    # D = 0.5 everywhere within range: each cell centre in the disk carries ln 2
    z = disk_effort(lambda d: np.full(np.shape(d), 0.5), 1000.0, 500.0, 500.0, 1500.0, 0.0)
    # centres at (i, j) km from the scan, i^2 + j^2 <= 2.25: 9 cells (the 3 x 3 block)
    assert z == pytest.approx(9 * math.log(2.0), rel=1e-12)


def test_pos_interval_holds_on_every_step_of_flown_missions(small):
    w = world(small)
    g = w.grid
    q = normalised_prior(None, g.active)
    band = w.band
    for method, seed in (("possibilistic", 1), ("bayes-mid", 2), ("bayes-true:lawnmower", 3)):
        res = fly(small, method, seed, steps=40)
        scans = res.path[1:]
        r = small.sensor.max_range_m
        lo, _, _ = pos_along(g, q, band.lo, scans, r)
        true, area, disk = pos_along(g, q, w.true_curve, scans, r)
        hi, _, _ = pos_along(g, q, band.hi, scans, r)
        assert np.all(lo <= true + 1e-12) and np.all(true <= hi + 1e-12), method
        assert np.all(np.diff(true) >= -1e-15) and true[-1] <= 1.0 + 1e-12
        assert np.all(area <= disk + 1e-9)  # effort outside the area counts in the disks
        bound = np.array([uniform_bound(z, g.n_active) for z in disk])
        assert np.all(true <= bound + 1e-12), method  # no path beats the optimal allocation


def test_pos_is_the_simulator_detection_rate():
    # the simulator's own detections against the accounting (SPEC §11.2 check, small): with
    # targets placed uniformly, the mean fraction detected over runs lies within the 95 %
    # binomial band around the mean POS(true) of the paths flown
    from possearch.config.scenario import from_dict
    from tests.conftest import small_dict

    d = small_dict()
    d["targets"].update(placement="uniform", count=30)
    sc = from_dict(d)
    w = world(sc)
    q = normalised_prior(None, w.grid.active)
    runs, steps = 200, 8
    fractions, pos = [], []
    for run in range(runs):
        res = fly(sc, "bayes-true", 7, run=run, steps=steps)
        fractions.append(res.final()["targets_detected"] / 30)
        pos.append(res.final()["pos"])  # the production column
        if run < 3:  # ... which is the oracle's
            p, _, _ = pos_along(w.grid, q, w.true_curve, res.path[1:], sc.sensor.max_range_m)
            assert p[-1] == pytest.approx(pos[-1], rel=1e-12, abs=1e-15)
    mean_pos = float(np.mean(pos))
    n = runs * 30
    band = 1.96 * math.sqrt(mean_pos * (1 - mean_pos) / n)
    # targets of one run are not independent of its path, but each run's targets are drawn
    # independently of it: the band is the binomial one of SPEC §11.2
    assert abs(float(np.mean(fractions)) - mean_pos) <= band + 1e-12, (np.mean(fractions), mean_pos)


def _fleet_scans(res) -> np.ndarray:
    """Every drone's scan positions in the order the stepper applies them (step, then
    drone; one scan per action when ``scan_interval_s`` is 0)."""
    n = res.n_steps
    return np.array([res.paths[i][k + 1] for k in range(n) for i in range(res.n_drones)])


@pytest.mark.parametrize("method,drones", [("bayes-mid", 1), ("possibilistic", 2)])
def test_step_columns_equal_the_numpy_oracle(method, drones):
    from possearch.config.scenario import from_dict
    from tests.conftest import small_dict

    d = small_dict()
    d["drone"].update(count=drones)
    sc = from_dict(d)
    w = world(sc)
    g = w.grid
    q = normalised_prior(None, g.active)
    res = fly(sc, method, 3, steps=25)
    scans = _fleet_scans(res)
    r = sc.sensor.max_range_m
    rows = res.columns["drone"] == 0
    col = {c: res.columns[c][rows] for c in ("pos", "pos_lo", "pos_hi", "pos_assumed",
                                               "effort", "effort_available", "pos_bound",
                                               "efficiency")}  # fmt: skip
    last = np.arange(1, res.n_steps + 1) * drones - 1  # the fleet's last scan of each step
    true, area, disk = pos_along(g, q, w.true_curve, scans, r)
    lo, _, _ = pos_along(g, q, w.band.lo, scans, r)
    hi, _, _ = pos_along(g, q, w.band.hi, scans, r)
    np.testing.assert_allclose(col["pos"], true[last], rtol=1e-11, atol=1e-15)
    np.testing.assert_allclose(col["pos_lo"], lo[last], rtol=1e-11, atol=1e-15)
    np.testing.assert_allclose(col["pos_hi"], hi[last], rtol=1e-11, atol=1e-15)
    np.testing.assert_allclose(col["effort"], area[last], rtol=1e-11)
    np.testing.assert_allclose(col["effort_available"], disk[last], rtol=1e-11)
    bound = np.array([uniform_bound(z, g.n_active) for z in disk[last]])
    np.testing.assert_allclose(col["pos_bound"], bound, rtol=1e-12)
    np.testing.assert_allclose(col["efficiency"], true[last] / bound, rtol=1e-11)
    if method == "bayes-mid":  # the curve this belief assumes: the band's mid-point
        mid, _, _ = pos_along(g, q, w.band.mid, scans, r)
        np.testing.assert_allclose(col["pos_assumed"], mid[last], rtol=1e-11, atol=1e-15)
    else:
        assert np.all(np.isnan(col["pos_assumed"]))


def test_accountant_on_a_non_uniform_prior_uses_the_water_filling():
    from possearch.accounting import Accountant

    g = Grid(12, 10, 500.0)
    rng = np.random.default_rng(11)
    q = normalised_prior(rng.random(g.n_cells) ** 3, g.active)
    from possearch.world.sensor import Band, GaussianCurve

    true = GaussianCurve(800.0, 200.0)
    band = Band.from_pair(GaussianCurve(600.0, 150.0), GaussianCurve(1200.0, 300.0))
    acc = Accountant(g, q, true, band, None, 2000.0, 100.0)
    scans = rng.uniform(0.0, 5000.0, size=(15, 2))
    p, area, disk = pos_along(g, q, true, scans, 2000.0, 100.0)
    alloc = Allocation.of(q)
    for s, (x, y) in enumerate(scans):
        cells, ranges = g.disk(float(x), float(y), 2000.0, 100.0)
        acc.scan(cells, ranges, float(x), float(y))
        row = dict(zip(("pos", "pos_lo", "pos_hi", "pos_assumed", "effort", "effort_available",
                        "pos_bound", "efficiency"), acc.row(), strict=True))  # fmt: skip
        assert row["pos"] == pytest.approx(p[s], rel=1e-11, abs=1e-15)
        assert row["effort_available"] == pytest.approx(disk[s], rel=1e-11)
        assert row["pos_bound"] == pytest.approx(alloc.bound(disk[s]), rel=1e-12)
        assert row["pos_lo"] <= row["pos"] + 1e-12 <= row["pos_hi"] + 2e-12
        assert row["pos"] <= row["pos_bound"] + 1e-12
        assert math.isnan(row["pos_assumed"])


def test_first_detections_agree_with_the_count(small):
    res = fly(small, "bayes-true", 5, steps=40)
    k = res.detected_k
    assert k.size == small.targets.count and k.min() >= 0 and k.max() <= 40
    counts = res.fleet("targets_detected")
    for step in range(1, 41):
        assert int(np.count_nonzero((k > 0) & (k <= step))) == counts[step - 1]
    elapsed = res.fleet("elapsed_s")
    found = k > 0
    assert found.any()  # a case that says something
    np.testing.assert_array_equal(res.detected_s[found], elapsed[k[found] - 1])
    assert np.all(np.isnan(res.detected_s[~found]))


def test_sweep_width_of_a_gaussian_curve_against_numerical_integration():
    # W of a straight track with a scan every 300 m, against scipy's quad of the lateral-range
    # curve built by hand (the along-track phase averaged by quad too)
    from scipy.integrate import quad

    from possearch.world.sensor import GaussianCurve

    curve = GaussianCurve(900.0, 250.0)
    spacing, rng_m, alt = 300.0, 2000.0, 150.0

    def lateral(x: float) -> float:
        def miss(phase: float) -> float:
            along = (np.arange(-10, 11) + phase) * spacing
            slant = np.sqrt(x * x + along**2 + alt * alt)
            d = np.where(slant <= rng_m, curve(slant), 0.0)
            return float(np.prod(1.0 - d))

        return 1.0 - quad(miss, 0.0, 1.0, limit=200)[0]

    edge = math.sqrt(rng_m**2 - alt**2)
    expected = 2.0 * quad(lateral, 0.0, edge, limit=200, points=[edge * 0.5])[0]
    got = sweep_width(curve, spacing, rng_m, alt, phases=256)
    assert got == pytest.approx(expected, rel=2e-3)


def _lateral_naive(curve, spacing, max_range, alt, phases):
    # the definition, computed whole: every phase, every curve called on its own
    x = np.linspace(0.0, max_range, 801)
    n = int(math.ceil(max_range / spacing)) + 1
    scans = np.arange(-n, n + 1, dtype=np.float64)
    phase = (np.arange(phases, dtype=np.float64) + 0.5) / phases
    along = (scans[None, :] + phase[:, None]) * spacing
    horiz = np.hypot(x[:, None, None], along[None, :, :])
    slant = np.sqrt(horiz * horiz + alt * alt)
    inside = slant <= max_range
    d = np.zeros(slant.shape)
    d[inside] = curve(slant[inside])
    return 1.0 - np.prod(1.0 - d, axis=2).mean(axis=1)


@pytest.mark.parametrize("phases", [64, 7])
def test_lateral_range_curves_equal_each_curve_computed_whole_to_the_last_bit(phases):
    # the curves of a band share their ranges and their parts, and half of the phases are
    # mirrored (an even count; seven is computed whole): the same values bit for bit as the
    # definition computed for each curve alone, a mixture and an unhashable callable included
    from possearch.accounting import lateral_range_curves
    from possearch.world.sensor import EnvelopeCurve, GaussianCurve, MixtureCurve

    a, b = GaussianCurve(750.0, 200.0), GaussianCurve(2000.0, 500.0)
    curves = [GaussianCurve(1200.0, 300.0), EnvelopeCurve(a, b, "min"), EnvelopeCurve(a, b, "max"),
              MixtureCurve(a, b, 0.3), lambda r: np.exp(-np.asarray(r) / 900.0)]  # fmt: skip
    for spacing, alt in ((360.0, 0.0), (1250.0, 120.0)):
        _, got = lateral_range_curves(curves, spacing, 2500.0, alt, phases=phases)
        for curve, lat in zip(curves, got, strict=True):
            want = _lateral_naive(curve, spacing, 2500.0, alt, phases)
            assert lat.tobytes() == want.tobytes()


def test_columns_travel_through_the_store_and_the_report(tmp_path, small):
    import csv

    from possearch.experiment.runner import run_experiment
    from possearch.report import accounting as report_accounting
    from possearch.report.tables import load, write_outputs

    sc = small
    out = tmp_path / "e"
    run_experiment(sc, out, ["possibilistic", "bayes-mid"], runs=3, steps=12, seed=4)
    write_outputs(out, figures=False)
    data = load(out)
    for m in ("possibilistic", "bayes-mid"):
        for r in data.runs:
            res = fly(sc, m, 4, run=r, steps=12)
            for c in ("pos", "pos_lo", "pos_hi", "pos_bound", "efficiency", "effort"):
                np.testing.assert_array_equal(data.metric[m][c][data.runs.index(r)], res.fleet(c))
            row = next(x for x in data.run_rows if x["method"] == m and x["run"] == r)
            np.testing.assert_array_equal(row["detected"], res.detected_k)
    assert np.all(np.isnan(data.metric["possibilistic"]["pos_assumed"]))  # NULL read as NaN
    assert not np.any(np.isnan(data.metric["bayes-mid"]["pos_assumed"]))
    table = list(csv.DictReader((out / "mean_pos.csv").read_text().splitlines()))
    assert len(table) == 12
    for m in ("possibilistic", "bayes-mid"):
        mean = data.metric[m]["pos"].mean(axis=0)
        got = np.array([float(t[f"{m}.pos"]) for t in table])
        np.testing.assert_allclose(got, mean, atol=5e-7)  # written with 6 decimals
        frac = report_accounting.detected_fraction(data, m).mean(axis=0)
        np.testing.assert_allclose([float(t[f"{m}.detected"]) for t in table], frac, atol=5e-7)
    steps = list(csv.DictReader((out / "steps.csv").read_text().splitlines()))
    assert {s["pos_assumed"] for s in steps if s["method"] == "possibilistic"} == {"nan"}
    report = (out / "report.md").read_text()
    assert "## Search-theory accounting" in report and "Sweep width W" in report
    assert "uses its effort best" in report
    data.store.close()


def test_outside_effort_on_a_masked_grid_equals_the_sum_over_the_disk():
    """The rows the prefix counts skip hold no inactive cell: the effort outside the area is
    the naive sum over the disk's lattice cells that are not active cells of the grid, on a
    grid with holes and a missing corner, from inside, at the edges and outside."""
    from possearch.accounting import inactive_before, outside_effort
    from possearch.world.sensor import GaussianCurve, tabulate

    rng = np.random.default_rng(11)
    mask = rng.uniform(size=(30, 40)) > 0.03
    mask[20:, 30:] = False
    g = Grid(40, 30, 100.0, mask)
    curve = GaussianCurve(350.0, 92.0)
    radius = 1000.0
    t = tabulate(curve, radius)
    holes = inactive_before(g)
    n = int(math.ceil(radius / g.cell_m)) + 1
    for x, y in [*rng.uniform(-500, 4500, (60, 2)), (0.0, 0.0), (4000.0, 3000.0), (50.0, 50.0)]:
        cx, cy = int(math.floor(x / 100.0)), int(math.floor(y / 100.0))
        want = 0.0
        for iy in range(cy - n, cy + n + 1):
            for ix in range(cx - n, cx + n + 1):
                if 0 <= iy < 30 and 0 <= ix < 40 and mask[iy, ix]:
                    continue
                r = math.hypot((ix + 0.5) * 100.0 - x, (iy + 0.5) * 100.0 - y)
                if r <= radius:
                    want -= math.log1p(-min(float(curve(np.array([r]))[0]), 1 - 1e-12))
        got = outside_effort(float(x), float(y), g.form, radius, 0.0, t.form, t.ta, t.tb, holes)
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12), (x, y)


def test_the_assumed_mid_point_rides_in_the_band_pass():
    """A Bayes belief's curve on the band (its mid-point, lo or hi) is computed from the
    band's own reads (no pass of its own); a curve off the band keeps its pass."""
    from possearch.accounting import Accountant
    from possearch.config.scenario import load_config
    from possearch.world.sensor import GaussianCurve

    w = world(load_config("paper"))
    for curve, weight in ((w.band.mid, 0.5), (w.band.lo, 0.0), (w.band.hi, 1.0)):
        a = Accountant.for_world(w, curve)
        assert a.mix_miss is a.miss[3] and a.mix_w == weight and a.singles == []
    off = Accountant.for_world(w, GaussianCurve(5000.0, 900.0))
    assert off.mix_miss.size == 0 and [i for i, _ in off.singles] == [3]


def test_the_bound_entry_point_gives_the_dispatchers_bits_and_checks_what_comes_in():
    """The accountant calls its band kernel's compiled entry point once bound (its own
    arguments keep their types): scan by scan along a flown path its miss maps and every
    column equal to the last bit those of an accountant that always goes through numba's
    dispatcher; cells or ranges of another kind (int32, strided, read-only, a list) are never
    given to the entry point, and give the same numbers through the dispatcher."""
    from possearch._jit import c_vector, compiled_for
    from possearch.accounting import Accountant, scan_truth_band
    from possearch.config.scenario import load_config
    from possearch.world.sensor import Simulator

    sc = load_config("paper")
    w = world(sc)
    res = fly(sc, "bayes-mid", 0, 1, 60, stop_epsilon=0.0)
    sim = Simulator(w.grid, w.truth)
    bound, plain = (Accountant.for_world(w, w.band.mid) for _ in range(2))
    for x, y in zip(res.columns["x_m"], res.columns["y_m"], strict=True):
        cells, ranges = sim.sensing_area(float(x), float(y))
        bound.scan(cells, ranges, x, y)
        plain.scan(cells, ranges, x, y)
        plain._band_entry = None  # the dispatcher at every scan
        assert bound._band_entry is not None and not hasattr(bound._band_entry, "py_func")
        assert bound.row() == plain.row() or all(
            a == b or (math.isnan(a) and math.isnan(b))
            for a, b in zip(bound.row(), plain.row(), strict=True)
        )
    for a, b in zip(bound.miss, plain.miss, strict=True):
        assert a.tobytes() == b.tobytes()
    cells, ranges = sim.sensing_area(30_000.0, 30_000.0)
    frozen = ranges.copy()
    frozen.setflags(write=False)
    strided = np.repeat(ranges, 2)[::2]
    odd = [(cells.astype(np.int32), ranges), (cells, strided), (cells, frozen),
           (cells, list(ranges)), (cells[None, :], ranges)]  # fmt: skip
    assert c_vector(cells, np.int64) and c_vector(ranges, np.float64)
    for c, r in odd:
        assert not (c_vector(c, np.int64) and c_vector(r, np.float64))
    for c, r in odd[2:3]:  # read-only ranges (a live scan's, say): the dispatcher's numbers
        one, two = (Accountant.for_world(w, w.band.mid) for _ in range(2))
        one.scan(cells, ranges, 30_000.0, 30_000.0)
        two.scan(c, r, 30_000.0, 30_000.0)
        assert one.row() == two.row()
    # a signature never compiled has no entry point
    assert compiled_for(scan_truth_band, (np.zeros(3, np.float32),) * 20) is None
