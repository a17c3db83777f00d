import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from possearch.reference.sensor import simulate_scan
from possearch.world.grid import Grid
from possearch.world.sensor import (
    Band,
    GaussianCurve,
    SensorTruth,
    TableCurve,
    cell_detection,
    first_outside_band,
    gaussian_pd,
)


def test_eq18_hand_values():
    # D(mu) = 1 - Phi(0) = 0.5; D(mu + sigma) = 1 - Phi(1) = 0.15865525393145707
    d = np.array([3000.0, 3800.0, 2200.0])
    got = gaussian_pd(d, 3000.0, 800.0)
    np.testing.assert_allclose(got, [0.5, 0.15865525393145707, 0.8413447460685429], rtol=1e-14)


def test_eq18_far_tail_has_no_cancellation():
    # 1 - Phi(12) ~ 1.78e-33: computed directly, not as 1 - (1 - tiny) = 0
    v = gaussian_pd(np.array([12.0]), 0.0, 1.0)[0]
    assert 1.7e-33 < v < 1.8e-33


def test_band_is_pointwise_min_max_and_mid_is_pointwise_mean():
    a, b = GaussianCurve(3000.0, 800.0), GaussianCurve(8000.0, 2000.0)
    band = Band.from_pair(b, a)  # order of the pair does not matter
    d = np.linspace(0, 10000, 101)
    np.testing.assert_array_equal(band.lo(d), np.minimum(a(d), b(d)))
    np.testing.assert_array_equal(band.hi(d), np.maximum(a(d), b(d)))
    lo, hi = band.bounds(d)
    np.testing.assert_array_equal(lo, band.lo(d))
    np.testing.assert_array_equal(hi, band.hi(d))
    # the mid-point curve is the mean of the bounds, not the curve of mean parameters
    np.testing.assert_allclose(band.mid(d), 0.5 * (a(d) + b(d)), rtol=1e-15)
    averaged_params = GaussianCurve(5500.0, 1400.0)
    assert np.max(np.abs(band.mid(d) - averaged_params(d))) > 0.01


def test_paper_mid_point_overestimates_true_curve():
    # SPEC §7: the mid-point curve overestimates the true Pd by up to ~0.5 at 4-6 km
    band = Band.from_pair(GaussianCurve(3000.0, 800.0), GaussianCurve(8000.0, 2000.0))
    d = np.linspace(4000, 6000, 201)
    gap = band.mid(d) - GaussianCurve(3500.0, 920.0)(d)
    assert 0.4 < gap.max() < 0.6


def test_table_curve_interpolates_and_is_flat_outside():
    t = TableCurve((0.0, 1000.0, 2000.0), (1.0, 0.6, 0.0))
    np.testing.assert_allclose(t(np.array([500.0, 1500.0, 5000.0])), [0.8, 0.3, 0.0])


def test_first_outside_band_names_the_distance():
    band = Band.from_pair(GaussianCurve(3000.0, 800.0), GaussianCurve(8000.0, 2000.0))
    assert first_outside_band(GaussianCurve(3500.0, 920.0), band, 10000.0) is None
    # a true curve above the upper edge beyond ~8 km
    at = first_outside_band(GaussianCurve(9000.0, 500.0), band, 10000.0)
    assert at is not None and 0.0 <= at <= 10000.0
    t = GaussianCurve(9000.0, 500.0)
    assert t(np.array([at]))[0] > band.hi(np.array([at]))[0]


@given(st.floats(0, 1), st.floats(0, 1))
def test_cell_detection_combined_bounds(d, f):
    # 1 - (1-D)(1-F) lies in [max(D, F), D + F] and in [0, 1]
    v = float(cell_detection(np.array([d]), f, "combined")[0])
    assert max(d, f) - 1e-15 <= v <= min(1.0, d + f) + 1e-15
    assert float(cell_detection(np.array([d]), f, "paper")[0]) == d


def test_cell_detection_hand():
    # D = 0.5, F = 0.1: 1 - 0.5 * 0.9 = 0.55
    assert cell_detection(np.array([0.5]), 0.1, "combined")[0] == pytest.approx(0.55, abs=1e-15)


def test_simulated_detection_and_false_alarm_rates():
    """Empirical rates vs D and F, within 5 binomial standard errors (seeded)."""
    g = Grid(40, 40, 1000.0)
    pd = GaussianCurve(3000.0, 800.0)
    truth = SensorTruth(pd, 0.02, 8000.0, 0.0, 0.0)
    rng = np.random.default_rng(12345)
    # targets on a ring at 3.4 km (D = 1 - Phi(0.5) = 0.3085) and at 9 km (beyond range)
    ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    ring = np.column_stack([20000 + 3400 * np.cos(ang), 20000 + 3400 * np.sin(ang)])
    far = np.array([[20000.0 + 9000.0, 20000.0]])
    targets = np.vstack([ring, far])
    n_scans = 400
    hits = np.zeros(targets.shape[0])
    fa_cells = 0
    fov_total = 0
    target_cells = set(g.cell_of(targets[:, 0], targets[:, 1]).tolist())
    for _ in range(n_scans):
        s = simulate_scan(rng, g, 20000.0, 20000.0, targets, truth)
        hits += s.detected
        # zero noise: a detected target reports in its own cell, so the other reporting
        # cells are false alarms
        fa_cells += len(set(s.report_cells.tolist()) - target_cells)
        fov_total += s.fov_cells.size - len(target_cells & set(s.fov_cells.tolist()))
    p = pd(np.array([3400.0]))[0]
    n = n_scans * ring.shape[0]
    se = math.sqrt(p * (1 - p) / n)
    assert abs(hits[:-1].sum() / n - p) < 5 * se
    assert hits[-1] == 0  # nothing comes from beyond max_range
    se_f = math.sqrt(0.02 * 0.98 / fov_total)
    assert abs(fa_cells / fov_total - 0.02) < 5 * se_f


def test_reports_are_noisy_in_range_and_bearing():
    g = Grid(40, 40, 1000.0)
    truth = SensorTruth(GaussianCurve(1e9, 1.0), 0.0, 8000.0, 100.0, math.radians(1.0))
    rng = np.random.default_rng(3)
    targets = np.array([[25000.0, 20000.0]])  # 5 km east of the drone, always detected
    cells = [
        simulate_scan(rng, g, 20000.0, 20000.0, targets, truth).report_cells for _ in range(300)
    ]
    flat = np.concatenate(cells)
    assert flat.size == 300  # detected every scan, one reporting cell each
    # 1 deg at 5 km is 87 m of cross-range spread: reports land in more than one cell
    assert len(set(flat.tolist())) > 1
    centres = g.cell_centre(flat)
    assert np.all(np.abs(centres[:, 0] - 25000.0) < 1500.0)
    assert np.all(np.abs(centres[:, 1] - 20000.0) < 1500.0)


def test_scan_replays_with_same_stream():
    g = Grid(20, 20, 1000.0)
    truth = SensorTruth(GaussianCurve(3000.0, 800.0), 0.05, 5000.0, 100.0, 0.02)
    targets = np.array([[9000.0, 9000.0], [12000.0, 8000.0]])
    a = simulate_scan(np.random.default_rng(5), g, 10000.0, 10000.0, targets, truth)
    b = simulate_scan(np.random.default_rng(5), g, 10000.0, 10000.0, targets, truth)
    np.testing.assert_array_equal(a.report_cells, b.report_cells)
    np.testing.assert_array_equal(a.detected, b.detected)
