"""Planners beyond greedy (issue 11): reachable admissibility and the lawnmower."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from possearch import fly, load_config
from possearch.planning._kernels import orbit_inside, reachable
from possearch.planning.lawnmower import half_range, lanes, pattern
from possearch.world.airspace import kernel_args
from possearch.world.build import world
from possearch.world.grid import Grid
from possearch.world.motion import ActionSet, coordinated_turn
from possearch.world.sensor import GaussianCurve


def _outside(res, w=100_000.0, h=90_000.0) -> int:
    x, y = res.columns["x_m"], res.columns["y_m"]
    return int(np.count_nonzero((x < 0) | (x > w) | (y < 0) | (y > h)))


@pytest.mark.slow
def test_reachable_keeps_every_pose_inside_over_the_paper_starts_with_jitter():
    jitter = ["drone.start_jitter_m=5000", "drone.start_jitter_deg=30"]
    spec = load_config("paper", sets=jitter)
    reach = load_config("paper", sets=[*jitter, 'planner.admissibility="reachable"'])
    left = sum(_outside(fly(spec, "bayes-true", 0, run, 220, stop_epsilon=0.0))
               for run in range(30))  # fmt: skip
    assert left > 0  # the spec's rule leaves S near its edges (0.1: 0-14 of 220 steps)
    for run in range(100):
        res = fly(reach, "bayes-true", 0, run, 220, stop_epsilon=0.0)
        assert _outside(res) == 0, run


def _brute(x, y, th, actions, speed, depth, w, h) -> bool:
    """Some sequence of ``depth`` actions keeps every end pose in [0, w] x [0, h]."""
    for seq in itertools.product(range(len(actions)), repeat=depth):
        px, py, pt = x, y, th
        ok = True
        for a in seq:
            px, py, pt = coordinated_turn(px, py, pt, speed, actions.omega[a], actions.duration[a])
            if not (0 <= px <= w and 0 <= py <= h):
                ok = False
                break
        if ok:
            return True
    return False


#: the zone-free arguments of the airspace-aware kernels
NO_ZONES = kernel_args(None)


def test_reachable_equals_brute_force_enumeration():
    actions = ActionSet(tuple(math.radians(w) for w in (-0.5, 0.0, 0.5)), (60.0, 120.0))
    speed, w, h = 30.0, 9_000.0, 7_000.0
    half, chord = actions.turn_constants(speed)
    rng = np.random.default_rng(2)
    agree = 0
    for _ in range(300):
        x, y = rng.uniform(0, w), rng.uniform(0, h)
        th = rng.uniform(-math.pi, math.pi)
        for depth in (1, 2, 3):
            want = _brute(x, y, th, actions, speed, depth, w, h)
            got = reachable(x, y, th, half, chord, depth, w, h, math.inf, math.inf, *NO_ZONES)
            assert got == want
            agree += not want
    assert agree > 10  # the enumeration met poses with no way to stay inside


def test_orbit_inside_by_hand():
    r = 1000.0
    # heading east at (5000, 1500): the left circle's centre is (5000, 2500), it spans
    # y 1500..3500; the right circle's centre (5000, 500) dips below 0
    none = np.zeros((0, 4))
    assert orbit_inside(5000.0, 1500.0, 0.0, r, math.inf, 10_000.0, 10_000.0, none)
    assert not orbit_inside(5000.0, 1500.0, 0.0, math.inf, r, 10_000.0, 10_000.0, none)
    assert not orbit_inside(5000.0, 900.0, math.pi, r, math.inf, 10_000.0, 10_000.0, none)
    # a zone edge 1 m inside the left circle (x = 5000 .. 5100 at y = 3499) blocks it; one
    # 1 m outside (y = 3501) does not
    inner = np.array([[5000.0, 3499.0, 5100.0, 3499.0]])
    outer = np.array([[5000.0, 3501.0, 5100.0, 3501.0]])
    assert not orbit_inside(5000.0, 1500.0, 0.0, r, math.inf, 10_000.0, 10_000.0, inner)
    assert orbit_inside(5000.0, 1500.0, 0.0, r, math.inf, 10_000.0, 10_000.0, outer)


def test_lanes_and_reversal_on_a_hand_drawn_area():
    g = Grid(20, 10, 1000.0)  # 20 km x 10 km
    a = lanes(g, 0.0, 4000.0, 2000.0, 2000.0)
    assert a == [((2000.0, 2000.0), (18000.0, 2000.0)), ((2000.0, 6000.0), (18000.0, 6000.0))]
    b = lanes(g, 0.0, 4000.0, 4000.0, 2000.0)  # half a spacing further
    assert [p[0][1] for p in b] == [4000.0, 8000.0]
    # from the south edge: nearest lane first, nearer end first, boustrophedon
    assert pattern(a, 15_000.0, 0.0) == [(18000.0, 2000.0), (2000.0, 2000.0), (2000.0, 6000.0),
                                         (18000.0, 6000.0)]  # fmt: skip
    # from the north: the pattern runs the other way (the reversal of the next pass)
    assert pattern(b, 17_000.0, 9_000.0) == [(18000.0, 8000.0), (2000.0, 8000.0),
                                             (2000.0, 4000.0), (18000.0, 4000.0)]  # fmt: skip
    # lanes heading north: v = -x runs from the east edge, so the first lane is half a
    # spacing from it
    v = lanes(g, math.pi / 2, 8000.0, 4000.0, 1000.0)
    assert [round(p[0][0], 6) for p in v] == [16000.0, 8000.0]
    assert all(round(p[0][1], 6) == 1000.0 and round(p[1][1], 6) == 9000.0 for p in v)


def test_default_spacing_is_twice_the_lower_curves_half_range():
    assert half_range(GaussianCurve(3000.0, 800.0), 10_000.0) == pytest.approx(3000.0, abs=1.0)


def test_lawnmower_flies_the_same_path_for_every_belief_and_stays_inside():
    sc = load_config("paper")
    a = fly(sc, "bayes-true:lawnmower", 0, 0, 220, stop_epsilon=0.0)
    b = fly(sc, "possibilistic:lawnmower", 0, 0, 220, stop_epsilon=0.0)
    for c in ("x_m", "y_m", "heading_rad", "turn_rate_rad_s", "duration_s"):
        assert a.columns[c].tobytes() == b.columns[c].tobytes()  # the belief does not steer
    # it leaves S only by SPEC §5's fallback (no admissible action), and never with the
    # reachable rule
    x, y, ev = a.columns["x_m"], a.columns["y_m"], a.columns["planner_evaluations"]
    out = (x < 0) | (x > 100_000.0) | (y < 0) | (y > 90_000.0)
    assert np.all(ev[out] == 0)
    safe = load_config("paper", sets=['planner.admissibility="reachable"'])
    assert _outside(fly(safe, "bayes-true:lawnmower", 0, 0, 220, stop_epsilon=0.0)) == 0
    assert not np.array_equal(a.columns["n_estimates"], b.columns["n_estimates"])
    # it sweeps: lanes 6 km apart (the lower curve's 50 % range is 3 km), east-west
    y = a.columns["y_m"]
    assert y.max() > 30_000.0 and np.ptp(a.columns["x_m"]) > 80_000.0


def _lateral_range(curve, max_range: float, spacing: float, x: np.ndarray) -> np.ndarray:
    """l(x): detection probability of a target at lateral offset x from an infinite
    straight track with glimpses every ``spacing`` at a uniformly random phase."""
    phases = (np.arange(400) + 0.5) / 400 * spacing
    j = np.arange(-int(max_range // spacing) - 2, int(max_range // spacing) + 3)
    along = phases[:, None] + j[None, :] * spacing  # (phase, glimpse)
    r = np.hypot(x[:, None, None], along[None])
    d = np.where(r <= max_range, curve(r), 0.0)
    return 1.0 - np.prod(1.0 - d, axis=2).mean(axis=1)


@pytest.mark.slow
def test_lawnmower_detections_match_the_lateral_range_prediction():
    """Classical check (Koopman; SPEC §10.6): in one full pattern, the fraction of uniformly
    placed targets detected matches 1 - prod_i (1 - l(x_i)), l the lateral-range curve of the
    true Pd with the glimpse spacing and x_i the target's offset from each track, within
    3 binomial standard deviations. Targets are counted where the tracks are straight (the
    middle of the lanes, more than a sensing range from turns and from the transit of the
    start); the tracks are the lines fitted to the flown scan poses there. Measured with
    this seed: 226 of 503 detected against 224.5 +- 4.7 expected (other seeds: within 1.6 sd).
    """
    from possearch.methods import make_planner
    from possearch.mission import place_targets
    from possearch.planning.base import PlanView
    from possearch.world.sensor import Simulator

    sets = ["area.width_m=80000", "area.height_m=48000", "drone.start_x_m=40000",
            "drone.durations_s=[60.0]", 'targets.placement="uniform"', "targets.count=3500",
            'planner.admissibility="reachable"', "planner.lane_spacing_m=14000"]  # fmt: skip
    sc = load_config("paper", sets=sets)  # lanes 14 km apart: coverage between them is partial
    rng = np.random.default_rng(11)
    targets = place_targets(rng, sc)
    planner = make_planner(sc, "bayes-true:lawnmower")
    sim = Simulator(world(sc).grid, world(sc).truth)
    actions, speed = world(sc).actions, sc.drone.speed_mps
    pose = world(sc).start_poses()[0].copy()
    detected = np.zeros(targets.shape[0], dtype=bool)
    scans = []
    for _ in range(2000):
        poses = pose[None].copy()
        poses.setflags(write=False)
        view = PlanView(world(sc).grid, poses, 0, speed, actions, None, 1e-9, 0.0, 3)  # type: ignore[arg-type]
        a = planner.plan(view, rng).action
        if planner.route[0][2] > 0:
            break  # the first full pattern is flown
        ex, ey, eth = actions.end_poses(*pose, speed)
        pose = np.array([ex[a], ey[a], eth[a]])
        detected |= sim.scan(rng, pose[0], pose[1], targets).detected
        scans.append(pose[:2].copy())
    else:
        raise AssertionError("the pattern did not end")
    scans = np.asarray(scans)
    spacing = 14000.0
    lanes_y = np.arange(spacing / 2, 48000.0, spacing)
    tracks = []
    for y0 in lanes_y:
        on = (
            (np.abs(scans[:, 1] - y0) < spacing / 2) & (scans[:, 0] > 18000) & (scans[:, 0] < 62000)
        )
        slope, icpt = np.polyfit(scans[on, 0], scans[on, 1], 1)
        assert on.sum() > 15 and abs(slope) < 0.05  # a straight lane across the middle
        tracks.append((slope, icpt))
    glimpse = speed * 60.0
    keep = (targets[:, 0] > 30000) & (targets[:, 0] < 50000) & (targets[:, 1] > 20000)
    tx, ty = targets[keep, 0], targets[keep, 1]
    miss = np.ones(tx.size)
    for slope, icpt in tracks:
        offset = np.abs(ty - (icpt + slope * tx)) / np.hypot(1.0, slope)
        miss *= 1.0 - _lateral_range(world(sc).true_curve, sc.sensor.max_range_m, glimpse, offset)
    p = 1.0 - miss
    observed, expected = int(detected[keep].sum()), float(p.sum())
    sd = float(np.sqrt(np.sum(p * (1 - p))))
    assert tx.size > 500
    assert abs(observed - expected) <= 3 * sd, (observed, expected, sd)
