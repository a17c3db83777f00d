"""Search theory's accounting (SPEC §11.2; issue 21, the library part): POD and POS by hand,
the water-filling bound against a general solver, the uniform closed form, the sweep width
of a definite-range sensor in closed form, and the POS interval on flown paths."""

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
    runs, steps = 40, 15
    fractions, pos = [], []
    for run in range(runs):
        res = fly(sc, "bayes-true", 7, run=run, steps=steps)
        fractions.append(res.final()["targets_detected"] / 30)
        p, _, _ = pos_along(w.grid, q, w.true_curve, res.path[1:], sc.sensor.max_range_m)
        pos.append(p[-1])
    mean_pos = float(np.mean(pos))
    n = runs * 30
    band = 1.96 * math.sqrt(mean_pos * (1 - mean_pos) / n)
    # targets of one run are not independent of its path, but each run's targets are drawn
    # independently of it: the band is the binomial one of SPEC §11.2
    assert abs(float(np.mean(fractions)) - mean_pos) <= band + 1e-12, (np.mean(fractions), mean_pos)
