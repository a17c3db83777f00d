import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from possearch.world.motion import ActionSet, coordinated_turn


def test_quarter_turn_hand():
    # v = 1, omega = pi/2 rad/s, T = 1 s from (0, 0) heading east: a quarter circle of
    # radius 2/pi ending at (2/pi, 2/pi), heading north
    x, y, th = coordinated_turn(0.0, 0.0, 0.0, 1.0, math.pi / 2, 1.0)
    assert (float(x), float(y), float(th)) == pytest.approx((2 / math.pi, 2 / math.pi, math.pi / 2))


def test_matches_spec_formula_away_from_zero():
    x0, y0, th0, v, w, t = 100.0, -50.0, 0.7, 30.0, 0.004, 120.0
    th1 = th0 + w * t
    ex = x0 + v / w * (math.sin(th1) - math.sin(th0))
    ey = y0 - v / w * (math.cos(th1) - math.cos(th0))
    x, y, th = coordinated_turn(x0, y0, th0, v, w, t)
    assert (float(x), float(y), float(th)) == pytest.approx((ex, ey, th1), rel=1e-12)


def test_straight_line_at_zero_rate():
    # omega = 0: x' = x + v T cos(theta), y' = y + v T sin(theta)
    x, y, th = coordinated_turn(1.0, 2.0, 0.3, 30.0, 0.0, 60.0)
    assert float(x) == pytest.approx(1.0 + 1800.0 * math.cos(0.3), rel=1e-15)
    assert float(y) == pytest.approx(2.0 + 1800.0 * math.sin(0.3), rel=1e-15)
    assert float(th) == 0.3


@given(st.floats(-math.pi, math.pi), st.floats(1.0, 200.0))
def test_continuous_at_zero_rate(theta, t):
    straight = np.array(coordinated_turn(0.0, 0.0, theta, 30.0, 0.0, t)[:2])
    for w in (1e-12, -1e-12, 1e-9, -1e-9):
        turned = np.array(coordinated_turn(0.0, 0.0, theta, 30.0, w, t)[:2])
        # the offset is about v T^2 w / 2 <= 30 * 4e4 * 1e-9 / 2 = 6e-4 m
        assert np.all(np.abs(turned - straight) < 1e-3)


@given(st.floats(-3.0, 3.0), st.sampled_from([0.001, -0.002, 0.0349]))
def test_full_turn_returns_to_start(theta, w):
    t = 2 * math.pi / abs(w)
    x, y, th = coordinated_turn(10.0, 20.0, theta, 30.0, w, t)
    assert (float(x), float(y)) == pytest.approx((10.0, 20.0), abs=1e-6 * 30.0 * t)
    assert float(th) == pytest.approx(theta + math.copysign(2 * math.pi, w))


@given(st.floats(-0.01, 0.01), st.floats(-3.0, 3.0))
def test_speed_is_conserved(w, theta):
    # the path length between samples dt apart is v dt (up to O(dt^3) chord error)
    ts = np.linspace(0.0, 120.0, 1201)
    x, y, _ = coordinated_turn(0.0, 0.0, theta, 30.0, w, ts)
    step = np.hypot(np.diff(x), np.diff(y))
    np.testing.assert_allclose(step, 3.0, rtol=1e-6)


def test_action_order_is_rates_then_durations():
    a = ActionSet((-0.1, 0.0, 0.1), (60.0, 120.0))
    assert len(a) == 6
    assert a.omega.tolist() == [-0.1, -0.1, 0.0, 0.0, 0.1, 0.1]
    assert a.duration.tolist() == [60.0, 120.0] * 3


def test_scan_times():
    assert ActionSet((0.0,), (120.0,)).scan_times(120.0).tolist() == [120.0]
    assert ActionSet((0.0,), (120.0,), 50.0).scan_times(120.0).tolist() == [50.0, 100.0, 120.0]
    assert ActionSet((0.0,), (120.0,), 60.0).scan_times(120.0).tolist() == [60.0, 120.0]


def test_end_poses_are_the_coordinated_turn_bit_for_bit():
    a = ActionSet(tuple(np.radians([-0.4, -0.1, 0.0, 0.3])), (60.0, 120.0))
    for x, y, th in [(0.0, 0.0, 0.0), (5e4, 1.2e3, 1.3), (-7.0, 9e4, -2.9)]:
        got = a.end_poses(x, y, th, 30.0)
        want = coordinated_turn(x, y, th, 30.0, a.omega, a.duration)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g, w)
