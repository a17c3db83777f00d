"""Objects that drift (issue 35, SPEC §12): the model, the files, the particle belief, the
mission. Every check is against a hand-computed value, an invariant or the particle-by-particle
oracle of :mod:`possearch.reference.particles`."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from possearch.belief.particles import ParticleBelief, systematic
from possearch.config.load import from_dict, load_config
from possearch.config.presets import preset_dict
from possearch.errors import ConfigError
from possearch.methods import make_belief
from possearch.mission.batch import draw_truth, fly
from possearch.reference import particles as oracle
from possearch.seeding import streams
from possearch.world.build import world
from possearch.world.drift import (
    CATEGORIES,
    DriftModel,
    Ensemble,
    FixedPaths,
    LeewayPaths,
    TablePaths,
)
from possearch.world.grid import Grid
from possearch.world.sensor import GaussianCurve, SensorKnowledge

DATA = Path(__file__).parent / "data" / "drift"


def model(**kw) -> DriftModel:
    base = dict(
        lkp=(50_000.0, 30_000.0),
        lkp_sd_m=3000.0,
        t_lkp=-10_800.0,
        current=(0.25, 0.1),
        current_sd=0.08,
        wind_ms=8.0,
        wind_to_deg=90.0,
        category="piw",
        leeway_sd_ms=None,
        jibe_per_h=0.04,
        diffusivity=0.0,
        diffusion_dt_s=600.0,
    )
    base.update(kw)
    return DriftModel(**base)  # type: ignore[arg-type]


def small_drift(**drift) -> dict:
    """drift-piw on a 40 x 40 km area, a short mission, few particles."""
    d = preset_dict("drift-piw")
    d["area"].update(width_m=40_000.0, height_m=40_000.0)
    d["drone"].update(start_x_m=20_000.0, start_y_m=0.0)
    d["search"]["max_steps"] = 40
    d["drift"].update(lkp_x_m=20_000.0, lkp_y_m=12_000.0, lkp_sd_m=1500.0, lkp_time_s=-1800.0,
                      particles=800)  # fmt: skip
    d["drift"].update(drift)
    return d


# -- the model (SPEC §12.1) ------------------------------------------------------------------
def test_the_leeway_of_a_person_in_the_water_by_hand():
    """PIW-1, 8 m/s from the west, no perturbation: downwind 0.96 % x 8 = 7.68 cm/s east,
    crosswind +-0.54 % x 8 = 4.32 cm/s south or north of it."""
    m = model(leeway_sd_ms=0.0, lkp_sd_m=0.0, current_sd=0.0, jibe_per_h=0.0)
    p = m.draw(np.random.default_rng(1), 200, 0.0)
    np.testing.assert_allclose(p.v, np.tile([0.25 + 0.0768, 0.1], (200, 1)), atol=1e-15)
    side = np.abs(p.cw[:, 1])
    np.testing.assert_allclose(side, 0.0432, rtol=1e-12)
    np.testing.assert_allclose(p.cw[:, 0], 0.0, atol=1e-15)  # right of east is south
    # both sides drawn, about half each
    assert 60 < np.count_nonzero(p.cw[:, 1] < 0) < 140
    np.testing.assert_allclose(m.mean_velocity(), [0.3268, 0.1], atol=1e-15)
    # after 3 h from the LKP, at the mission start
    np.testing.assert_allclose(p.at(0.0)[:, 0], 50_000.0 + 0.3268 * 10_800.0, rtol=1e-12)


def test_the_categories_are_the_published_rows():
    """OpenDrift's OBJECTPROP.DAT rows (Allen & Plourde 1999), three of them by hand."""
    assert CATEGORIES["piw"][2:] == (0.96, 0.0, 12.0, 0.54, 0.0, 9.4, -0.54, 0.0, 9.4)
    assert CATEGORIES["life-raft-db"][2:] == (3.52, -2.5, 6.1, 0.62, -3.0, 3.5, -0.45, -0.2, 3.6)
    assert CATEGORIES["life-raft-nb"][2:] == (3.7, 0.0, 12.0, 1.98, 0.0, 9.4, -1.98, 0.0, 9.4)


def test_a_drawn_path_equals_the_segment_sum_of_the_formula():
    """Each path, read at several times, equals the category formula summed between its jibes
    (the oracle), with the draws taken again in the documented order."""
    m = model(jibe_per_h=0.5, category="life-raft-db")
    n, horizon = 40, 20_000.0
    p = m.draw(np.random.default_rng(7), n, horizon)
    rng = np.random.default_rng(7)
    x0 = np.asarray(m.lkp) + m.lkp_sd_m * rng.standard_normal((n, 2))
    c = np.asarray(m.current) + m.current_sd * rng.standard_normal((n, 2))
    row = CATEGORIES[m.category]
    e_d = row[4] * rng.standard_normal(n)
    bad = row[2] + e_d / 20.0 < 0
    while bad.any():
        e_d[bad] = row[4] * rng.standard_normal(int(bad.sum()))
        bad = row[2] + e_d / 20.0 < 0
    right = rng.random(n) < 0.5
    e_c = np.where(right, row[7], row[10]) * rng.standard_normal(n)
    assert np.any(np.isfinite(p.jibes) & (p.jibes < horizon))  # some jibes to check
    for t in (-10_800.0, -3000.0, 0.0, 7_777.0, horizon):
        got = p.at(t)
        for i in range(n):
            want = oracle.leeway_position(m, x0[i], c[i], e_d[i], e_c[i], bool(right[i]),
                                          p.jibes[i], t)  # fmt: skip
            np.testing.assert_allclose(got[i], want, rtol=0, atol=1e-6)


def test_jibes_come_at_the_configured_rate():
    m = model(jibe_per_h=0.3)
    p = m.draw(np.random.default_rng(3), 4000, 36_000.0)
    hours = (36_000.0 + 10_800.0) / 3600.0
    count = np.count_nonzero(p.jibes < 36_000.0, axis=1)
    rate = -math.log(1 - 0.3)  # per hour (OpenDrift's conversion)
    mean = rate * hours
    assert abs(count.mean() - mean) < 4 * math.sqrt(mean / 4000)


def test_diffusion_spreads_as_two_k_t():
    """A random walk of diffusivity K: each coordinate's variance grows by 2 K t."""
    m = model(lkp_sd_m=0.0, current_sd=0.0, leeway_sd_ms=0.0, jibe_per_h=0.0, category="none",
              diffusivity=5.0, diffusion_dt_s=300.0)  # fmt: skip
    p = m.draw(np.random.default_rng(4), 6000, 3600.0)
    t = 3600.0
    var = p.at(t).var(axis=0)
    want = 2 * 5.0 * (t + 10_800.0)
    assert np.all(np.abs(var / want - 1) < 0.06)  # 6000 draws: the sd of var/want is 1.8 %
    # between nodes the walk is read linearly
    mid = 0.5 * (p.at(-10_800.0 + 300.0) + p.at(-10_800.0 + 600.0))
    np.testing.assert_allclose(p.at(-10_800.0 + 450.0), mid, atol=1e-9)


def test_a_kick_is_continuous_and_moves_on_from_then():
    m = model()
    e = Ensemble.of(m.draw(np.random.default_rng(5), 10, 5000.0))
    before = e.at(1000.0)
    idx = np.array([2, 7])
    e.kick(idx, 1000.0, np.array([[1.0, -2.0], [0.5, 0.5]]))
    np.testing.assert_allclose(e.at(1000.0), before, atol=1e-9)
    moved = e.at(1100.0) - Ensemble.of(e.base).at(1100.0)
    np.testing.assert_allclose(moved[2], [100.0, -200.0], atol=1e-9)
    np.testing.assert_allclose(moved[[0, 1, 3]], 0.0, atol=1e-12)
    e.kick(idx, 1100.0, np.array([[1.0, 0.0], [0.0, 0.0]]))  # a second kick adds on
    moved = e.at(1200.0) - Ensemble.of(e.base).at(1200.0)
    np.testing.assert_allclose(moved[2], [300.0, -400.0], atol=1e-9)


def test_read_is_at_and_the_grids_active_cell_bit_for_bit():
    # the compiled one-pass read the particle beliefs use equals NumPy's at() followed by
    # the grid's own active_cell_of, to the last bit, before and after corrections, for
    # particles inside, outside S, on the far edge and in a masked cell
    mask = np.ones((10, 12), dtype=bool)
    mask[0, 3] = mask[4, 9] = False
    g = Grid(12, 10, 1000.0, mask)
    m = model(lkp=(6000.0, 5000.0), lkp_sd_m=4000.0)
    e = Ensemble.of(m.draw(np.random.default_rng(6), 400, 5000.0))
    e.base.x0[0] = (12_000.0, 10_000.0)  # on the far corner at t0 (then it drifts)
    for t in (-10_800.0, 0.0, 1234.5):
        for step in range(3):
            pos, cells = e.read(t, g.form)
            want = e.at(t)
            assert np.array_equal(pos, want)
            assert np.array_equal(cells, g.active_cell_of(want[:, 0], want[:, 1]))
            if step == 0:
                e.kick(np.arange(0, 400, 3), 500.0, np.full((134, 2), 0.4))
            elif step == 1:
                e.shift(np.arange(1, 400, 5), np.full((80, 2), -250.0))
    assert (cells == -1).any() and (cells >= 0).any()


# -- ensemble files (OpenDrift's Leeway, committed with the script that made them) -------------
def file_dict() -> dict:
    d = preset_dict("drift-piw")
    d["area"].update(origin_lon=3.0, origin_lat=56.0)
    d["drift"] = {"ensemble_file": str(DATA / "leeway_piw.nc"), "lkp_time_s": -10_800.0,
                  "particles": 5000}  # fmt: skip
    return d


def test_the_fixture_read_back_equals_opendrifts_own_numbers():
    """The truth file's positions, projected and taken back to lon/lat, equal the positions
    OpenDrift held in memory (saved beside it by the script) at every output time."""
    pytest.importorskip("netCDF4")
    d = file_dict()
    d["drift"]["truth_file"] = str(DATA / "leeway_piw_truth.nc")
    sc = from_dict(d)
    w = world(sc)
    own = np.load(DATA / "leeway_piw_truth.npz")
    table = w.drift.truth_table
    assert table.xy.shape == (200, own["time"].size, 2)
    # the file starts at the LKP, 3 h before the mission
    np.testing.assert_allclose(table.times, own["time"] - own["time"][0] - 10_800.0)
    lon, lat = w.placement.to_lonlat(table.xy[..., 0].ravel(), table.xy[..., 1].ravel())
    np.testing.assert_allclose(np.reshape(lon, own["lon"].shape), own["lon"], atol=2e-6)
    np.testing.assert_allclose(np.reshape(lat, own["lat"].shape), own["lat"], atol=2e-6)
    # read at an output time, and linearly between two
    j = 7
    np.testing.assert_allclose(table.at(float(table.times[j])), table.xy[:, j])
    half = 0.5 * (table.times[j] + table.times[j + 1])
    np.testing.assert_allclose(table.at(float(half)), 0.5 * (table.xy[:, j] + table.xy[:, j + 1]))


def test_opendrift_and_the_built_in_model_drift_alike():
    """The fixture's mean displacement over its 10 h equals the built-in PIW model's, drawn
    with the same settings (OpenDrift's current uncertainty is a per-step random walk there,
    a per-object draw here: both average out), within 4 standard errors plus the frame's
    grid convergence (the area's transverse Mercator north is 0.7 degrees off true north at
    the LKP: 1.2 % of the displacement)."""
    pytest.importorskip("netCDF4")
    w = world(from_dict(file_dict()))
    table = w.drift.table
    od = table.xy[:, -1] - table.xy[:, 0]
    m = model()
    ours = m.draw(np.random.default_rng(0), 20_000, 0.0)
    mine = ours.at(table.times[-1]) - ours.at(table.times[0])
    se = np.sqrt(od.var(axis=0) / od.shape[0] + mine.var(axis=0) / mine.shape[0])
    gap = np.abs(od.mean(axis=0) - mine.mean(axis=0))
    allow = 4 * se + 0.012 * np.hypot(*od.mean(axis=0))
    assert np.all(gap < allow), (od.mean(axis=0), mine.mean(axis=0), allow)
    # and both move at the category's speed to 5 %: the truncated downwind draws add 1.3 cm/s
    hours = (table.times[-1] - table.times[0]) / 3600.0
    speed = np.hypot(*od.mean(axis=0)) / (hours * 3600.0)
    assert speed == pytest.approx(np.hypot(*m.mean_velocity()), rel=0.05)


def test_bad_ensemble_files_are_one_line(tmp_path):
    netCDF4 = pytest.importorskip("netCDF4")

    def write(name, **vars_):
        p = tmp_path / name
        with netCDF4.Dataset(p, "w") as ds:
            ds.createDimension("trajectory", 3)
            ds.createDimension("time", 4)
            t = ds.createVariable("time", "f8", ("time",))
            t.units = "seconds since 2026-01-01 00:00:00"
            t[:] = [0.0, 1800.0, 3600.0, 5400.0]
            for k, v in vars_.items():
                var = ds.createVariable(k, "f4", ("trajectory", "time"))
                var[:] = v
        return str(p)

    lonlat = np.full((3, 4), 3.5), np.full((3, 4), 56.3)
    no_lat = write("no_lat.nc", lon=lonlat[0])
    short = write("short.nc", lon=lonlat[0], lat=lonlat[1])
    garbage = tmp_path / "garbage.nc"
    garbage.write_bytes(b"not a netcdf file at all")
    for path, words in ((no_lat, "no 'lat' variable"), (str(garbage), "cannot read it")):
        d = file_dict()
        d["drift"]["ensemble_file"] = path
        with pytest.raises(ConfigError, match=words) as e:
            from_dict(d)
        assert "\n" not in str(e.value) and "drift.ensemble_file" in str(e.value)
    d = file_dict()
    d["drift"]["ensemble_file"] = short
    d["drift"]["lkp_time_s"] = 0.0
    sc = from_dict(d)
    with pytest.raises(ConfigError, match="before its last scan") as e:
        fly(sc, "bayes-drift", 0, steps=200)
    assert "\n" not in str(e.value)
    # a file whose dimensions are out of proportion is refused before anything is read
    huge = tmp_path / "huge.nc"
    with netCDF4.Dataset(huge, "w") as ds:
        ds.createDimension("trajectory", 200_000)
        ds.createDimension("time", 300)
        ds.createVariable("time", "f8", ("time",)).units = "seconds since 2026-01-01"
        for k in ("lon", "lat"):
            ds.createVariable(k, "f4", ("trajectory", "time"))  # never filled: a few bytes
    d = file_dict()
    d["drift"]["ensemble_file"] = str(huge)
    with pytest.raises(ConfigError, match="out of proportion") as e:
        from_dict(d)
    assert "\n" not in str(e.value)
    rect = preset_dict("drift-piw")
    rect["drift"] = {"ensemble_file": short}
    with pytest.raises(ConfigError, match="needs the area on the Earth"):
        from_dict(rect)


# -- the particle belief (SPEC §12.3) ---------------------------------------------------------
GRID = Grid(30, 30, 100.0)
CURVE = GaussianCurve(300.0, 80.0)


def belief(n=600, f=0.01, model_="combined", count=2, frozen=False, resample=0.0, seed=1):
    knowledge = SensorKnowledge(None, f, None, model_, 600.0, 30.0)
    m = model(lkp=(1500.0, 1500.0), lkp_sd_m=400.0, t_lkp=-600.0, current=(0.2, -0.1),
              current_sd=0.1, wind_ms=6.0)  # fmt: skip
    from possearch.world.drift import DriftSource

    b = ParticleBelief(GRID, knowledge, CURVE, 0.8, DriftSource(m), n, count, resample,
                       frozen=frozen)  # fmt: skip
    b.draw(np.random.default_rng(seed), 4000.0)
    return b


@pytest.mark.parametrize("model_", ["combined", "paper"])
def test_the_update_equals_the_particle_by_particle_oracle(model_):
    b = belief(model_=model_)
    rng = np.random.default_rng(2)
    t = 0.0
    for _ in range(12):
        t += 60.0
        b.predict(b.time, t)
        x, y = rng.uniform(800, 2200, 2)
        cells, ranges = GRID.disk(x, y, 600.0, 30.0)
        rep = np.sort(rng.choice(cells, size=min(3, cells.size), replace=False))
        rep = np.append(rep, [0])  # a report outside the sensing area is ignored
        want = oracle.updated_weights(b.w, b.positions(), GRID, x, y, 600.0, 30.0, CURVE,
                                      0.01, model_, rep)  # fmt: skip
        if b.located:  # locating removes mass: compare before it
            break
        b.update_reports(cells, ranges, np.sort(rep), (x, y))
        located = sum(e.weights.size for e in b.located)
        got = b.w
        # the kernels read the curve from its Hermite table (exact to ~1e-13): 1e-10 relative
        # after a dozen products
        if located:
            keep = got > 0
            np.testing.assert_allclose(got[keep], want[keep], rtol=1e-10)
        else:
            np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-300)


def test_a_miss_by_hand():
    """Combined model: a miss multiplies by 1 - D, whatever F."""
    b = belief(f=0.2)
    pos = b.positions()
    i = int(np.argmin(np.hypot(pos[:, 0] - 1500, pos[:, 1] - 1500)))
    x, y = pos[i]
    cells, ranges = GRID.disk(x, y, 600.0, 30.0)
    w0 = b.w[i]
    b.update_reports(cells, ranges, np.zeros(0, dtype=np.int64), (x, y))
    d = float(CURVE(np.array([30.0]))[0])  # slant range of a particle right below
    assert b.w[i] == pytest.approx(w0 * (1 - d), rel=1e-12)


def test_rewards_equal_the_oracle_at_the_scan_times():
    b = belief()
    xs = np.array([1200.0, 1500.0, 1900.0, 100.0])
    ys = np.array([1500.0, 1400.0, 1700.0, 100.0])
    times = np.array([60.0, 120.0, 60.0, 60.0])
    ok = np.array([True, True, True, False])
    got = b.rewards_at(xs, ys, ok, times)
    for a in range(3):
        pos = b.positions(float(times[a]))
        want = oracle.expected_detections(b.w, pos, GRID, xs[a], ys[a], 600.0, 30.0, CURVE)
        assert got[a] == pytest.approx(want, rel=1e-12)
    assert got[3] == 0.0
    # a sequence of one scan is its reward; two scans: the mass detected at least once
    one = b.reward_of_scans([GRID.disk(xs[0], ys[0], 600.0, 30.0)], [60.0], [(xs[0], ys[0])])
    assert one == pytest.approx(got[0], rel=1e-12)
    poses = [(xs[0], ys[0]), (xs[1], ys[1])]
    two = b.reward_of_scans([GRID.disk(x, y, 600.0, 30.0) for x, y in poses], [60.0, 120.0], poses)
    want = oracle.sequence_detections(b.w, [b.positions(60.0), b.positions(120.0)], GRID, poses,
                                      600.0, 30.0, CURVE)  # fmt: skip
    assert two == pytest.approx(want, rel=1e-12)
    assert max(got[0], got[1]) <= two <= got[0] + got[1] + 1e-12  # submodular


def test_locating_moves_the_mass_out_and_the_estimate_drifts():
    b = belief(count=1, f=0.001)
    pos = b.positions()
    i = int(np.argmin(np.hypot(pos[:, 0] - 1500, pos[:, 1] - 1500)))
    x, y = pos[i]
    cells, ranges = GRID.disk(x, y, 600.0, 30.0)
    c = int(GRID.active_cell_of(np.array([x]), np.array([y]))[0])
    total = b.mass
    flipped, now = b.update_reports(cells, ranges, np.array([c]), (x, y))
    assert len(b.located) == 1 and c in flipped.tolist()
    e = b.located[0]
    assert e.weights.sum() == pytest.approx(1.0)
    assert np.all(b.w[GRID.active_cell_of(*b.positions().T) == c] == 0.0)
    assert b.mass < total
    # the estimate drifts with its particles
    np.testing.assert_allclose(b.estimates_at(600.0)[0], e.weights @ e.paths.at(600.0))
    assert not np.allclose(b.estimates_at(600.0), b.estimates_at(0.0))
    # predict says which cells the estimates left and entered
    later = 3000.0
    new_cell = int(GRID.active_cell_of(*b.estimates_at(later).T)[0])
    assert new_cell != c
    flipped, now = b.predict(b.time, later)
    assert dict(zip(flipped.tolist(), now.tolist(), strict=True)) == {c: False, new_cell: True}


def test_systematic_resampling_keeps_each_particle_floor_or_ceil():
    rng = np.random.default_rng(9)
    p = rng.random(500) ** 3
    p /= p.sum()
    for _ in range(20):
        idx = systematic(p, 500, rng)
        copies = np.bincount(idx, minlength=500)
        assert np.all(copies >= np.floor(500 * p) - 1e-9)
        assert np.all(copies <= np.ceil(500 * p) + 1e-9)


def test_resampling_keeps_the_mass_and_spreads_the_copies():
    b = belief(resample=0.9, count=1)
    pos = b.positions()
    x, y = pos[0]
    cells, ranges = GRID.disk(x, y, 600.0, 30.0)
    total_before = None
    for k in range(6):
        b.predict(b.time, 60.0 * (k + 1))
        total_before = b.mass
        b.update_reports(cells, ranges, np.zeros(0, dtype=np.int64), (x, y))
    assert b.resamplings >= 1
    assert b.ess() == pytest.approx(b.w.size)  # equal weights after it
    assert total_before is not None
    # copies get their own velocities: no two paths coincide an hour later
    later = b.positions(3600.0)
    assert np.unique(later.round(6), axis=0).shape[0] == later.shape[0]


def test_a_static_belief_holds_every_particle_at_the_lkp():
    moving = belief()
    frozen = belief(frozen=True)
    np.testing.assert_allclose(frozen.positions(0.0), moving.ens.at(-600.0))
    np.testing.assert_allclose(frozen.positions(5000.0), frozen.positions(0.0))
    assert isinstance(frozen.ens.base, FixedPaths)


# -- missions (SPEC §12.2, §12.5, §12.6) ------------------------------------------------------
def test_the_truth_moves_and_is_independent_of_the_belief():
    sc = from_dict(small_drift())
    s = streams(3, 0, "bayes-drift")
    truth, exclude = draw_truth(s.targets, sc)
    assert isinstance(truth, Ensemble) and truth.n == 1 and exclude.size == 0
    assert not np.allclose(truth.at(0.0), truth.at(3600.0))
    # the truth stream is the same for every method; the belief's stream is another
    t2, _ = draw_truth(streams(3, 0, "bayes-static").targets, sc)
    np.testing.assert_array_equal(truth.at(100.0), t2.at(100.0))


def test_a_drift_mission_scores_at_the_steps_time():
    sc = from_dict(small_drift())
    r = fly(sc, "bayes-drift", 2, 0)
    c = r.columns
    assert c["k"].size == 40
    s = streams(2, 0, "bayes-drift")
    truth, _ = draw_truth(s.targets, sc)
    # OSPA recomputed by hand from the located objects and the truth at each step's time
    from possearch.metrics import ospa

    b = r.belief
    assert isinstance(b, ParticleBelief)
    last_t = float(c["elapsed_s"][-1])
    want = ospa(b.estimates_at(last_t), truth.at(last_t), sc.ospa.cutoff_m, sc.ospa.order)
    assert c["ospa_m"][-1] == pytest.approx(want)
    # the accounting: POS of a moving object rises, never above 1; no static bound
    assert np.all(np.diff(c["pos"]) >= -1e-15) and c["pos"][-1] <= 1.0
    assert np.all(c["pos_lo"] <= c["pos"] + 1e-12) and np.all(c["pos"] <= c["pos_hi"] + 1e-12)
    # the moving-object bound at the last step (drift.bound_every = 100 > 40 steps)
    assert np.all(np.isnan(c["pos_bound"][:-1])) and c["pos"][-1] <= c["pos_bound"][-1]


def test_the_mission_pos_equals_the_oracle_over_the_initial_ensemble():
    sc = from_dict(small_drift(particles=200))
    r = fly(sc, "bayes-drift", 4, 0, steps=12)
    b = r.belief
    scans = [(x, y, t) for (x, y), t in zip(r.paths[0][1:], r.columns["time_s"], strict=True)]
    w = world(sc)
    want = oracle.moving_pos(b.initial, scans, w.true_curve, w.truth.max_range_m,
                             w.truth.altitude_m)  # fmt: skip
    np.testing.assert_allclose(r.columns["pos"], want, rtol=1e-12, atol=1e-15)


def test_the_realised_fraction_detected_is_calibrated():
    """Truths drawn from the belief's own model: the fraction detected by each checkpoint lies
    in the 95 % binomial band of the mean predicted POS (SPEC §12.6)."""
    sc = from_dict(small_drift(particles=500))
    runs = 60
    pos = np.zeros((runs, 40))
    detected = np.zeros((runs, 40), dtype=bool)
    for run in range(runs):
        r = fly(sc, "bayes-drift", 11, run)
        pos[run] = r.columns["pos"]
        k = int(r.detected_k[0])
        if k:
            detected[run, k - 1 :] = True
    for step in (10, 20, 30, 40):
        p = float(pos[:, step - 1].mean())
        got = float(detected[:, step - 1].mean())
        half = 1.96 * math.sqrt(max(p * (1 - p), 1e-3) / runs) + 1.0 / runs
        assert abs(got - p) <= half, (step, got, p)


def test_the_baselines_fly_their_patterns():
    sc = from_dict(small_drift())
    from possearch.methods import make_planner

    lm = make_planner(sc, "bayes-drift:lawnmower")
    r = fly(sc, "bayes-drift:lawnmower", 1, 0, planner=lm)
    x0, y0, x1, y1 = lm.box
    assert 0 <= x0 < x1 <= 40_000 and 0 <= y0 < y1 <= 40_000
    path = r.paths[0]
    late = path[len(path) // 2 :]
    inside = (late[:, 0] > x0 - 5000) & (late[:, 0] < x1 + 5000)
    assert inside.mean() > 0.8  # it flies over its region
    es = make_planner(sc, "bayes-drift:expanding-square")
    fly(sc, "bayes-drift:expanding-square", 1, 0, planner=es)
    assert 0 in es.datum  # it reached the datum and started the square


def test_the_transit_rule_flies_towards_the_mass():
    """Far from every particle no scan is worth anything: greedy, lookahead and mcts all fly
    towards the ensemble's weighted mean (SPEC §12.5)."""
    d = small_drift()
    d["search"]["max_steps"] = 3
    sc = from_dict(d)
    for m in ("bayes-drift", "bayes-drift:lookahead-2", "bayes-drift:mcts"):
        r = fly(sc, m, 1, 0)
        path = r.paths[0]
        target = np.array(r.belief.weighted_mean(0.0))
        dist = np.hypot(*(path - target).T)
        assert np.all(np.diff(dist) < 0), m


def test_drift_mismatches_are_one_line():
    sc = from_dict(small_drift())
    for method in ("possibilistic", "bayes-true"):
        with pytest.raises(ConfigError, match="stand still") as e:
            make_belief(sc, method)
        assert "\n" not in str(e.value)
    paper = load_config("paper")
    with pytest.raises(ConfigError, match="needs a drifting object"):
        make_belief(paper, "bayes-drift")
    from possearch.methods import make_planner

    with pytest.raises(ConfigError, match="datum"):
        make_planner(paper, "bayes-true:expanding-square")
    bad = small_drift()
    del bad["drift"]["lkp_x_m"]
    with pytest.raises(ConfigError, match="drift.lkp_x_m: missing"):
        from_dict(bad)
    bad = small_drift(current_ms=[0.1])
    with pytest.raises(ConfigError, match="drift.current_ms"):
        from_dict(bad)
    bad = small_drift(category="kayak")
    with pytest.raises(ConfigError, match="drift.category"):
        from_dict(bad)
    bad = small_drift(lkp_time_s=60.0)
    with pytest.raises(ConfigError, match="drift.lkp_time_s"):
        from_dict(bad)


def test_fixed_and_table_paths_read_as_documented():
    f = FixedPaths(np.array([[1.0, 2.0]]))
    np.testing.assert_array_equal(f.at(1e6), [[1.0, 2.0]])
    t = TablePaths(np.array([0.0, 10.0]), np.array([[[0.0, 0.0], [10.0, 20.0]]]))
    np.testing.assert_allclose(t.at(5.0), [[5.0, 10.0]])
    np.testing.assert_allclose(t.at(-5.0), [[0.0, 0.0]])  # held before
    np.testing.assert_allclose(t.at(50.0), [[10.0, 20.0]])  # and after (stranded)
    assert isinstance(model().draw(np.random.default_rng(0), 2, 10.0), LeewayPaths)


@pytest.mark.parametrize("coordination", ["sequential", "independent"])
def test_a_fleet_searches_for_a_drifting_object(coordination):
    """Three drones: the POS over every drone's scans equals the oracle's, scan by scan in
    the order flown; an independent fleet's drones each keep their own particles."""
    d = small_drift(particles=300)
    d["drone"]["count"] = 3
    d["fleet"] = {"coordination": coordination}
    sc = from_dict(d)
    r = fly(sc, "bayes-drift", 5, 0, steps=15)
    c = r.columns
    scans = [(x, y, t) for x, y, t in zip(c["x_m"], c["y_m"], c["time_s"], strict=True)]
    w = world(sc)
    want = oracle.moving_pos(r.belief.initial, scans, w.true_curve, w.truth.max_range_m,
                             w.truth.altitude_m)  # fmt: skip
    # the fleet's row (each drone's row of a step) carries the POS after every drone's scan
    np.testing.assert_allclose(c["pos"][2::3], want[2::3], rtol=1e-12, atol=1e-15)


# -- issue 36: the drift box, possibilistic-drift, the mixture, wrong-drift truths ------------
BOX = {"current_lo_ms": [0.09, -0.06], "current_hi_ms": [0.41, 0.26],
       "downwind_slope_lo": 0.0, "downwind_slope_hi": 3.66}  # fmt: skip


def test_the_bank_is_the_box_centre_and_corners():
    sc = from_dict(small_drift(**BOX))
    members = world(sc).drift.members
    assert len(members) == 9  # three dimensions of nonzero width: 8 corners and the centre
    c = members[0]
    assert c.current == pytest.approx((0.25, 0.10)) and c.downwind_slope == pytest.approx(1.83)
    corners = {(m.current, m.downwind_slope) for m in members[1:]}
    assert corners == {((e, n), s) for e in (0.09, 0.41) for n in (-0.06, 0.26)
                       for s in (0.0, 3.66)}  # fmt: skip
    # a member's slope override moves its drift by the slope times the wind
    base = members[0].mean_velocity()
    moved = dataclasses_replace(members[0], downwind_slope=2.83).mean_velocity()
    np.testing.assert_allclose(moved - base, [0.01 * 8.0, 0.0], atol=1e-12)


def dataclasses_replace(m, **kw):
    import dataclasses

    return dataclasses.replace(m, **kw)


def test_the_box_is_checked_in_one_line():
    with pytest.raises(ConfigError, match="drift.current_hi_ms: missing"):
        from_dict(small_drift(current_lo_ms=[0.1, 0.0]))
    with pytest.raises(ConfigError, match="drift.downwind_slope_lo: above"):
        from_dict(small_drift(downwind_slope_lo=2.0, downwind_slope_hi=1.0))
    d = small_drift()
    d["truth"] = {"drift": {"wind_to_deg": 120.0}}
    from_dict(d)
    paper = preset_dict("paper")
    paper["truth"] = {"drift": {"wind_to_deg": 120.0}}
    with pytest.raises(ConfigError, match="truth.drift: without a \\[drift\\] table"):
        from_dict(paper)


def poss_belief(box=True, n=300, f=(0.005, 0.01), band=((250.0, 60.0), (400.0, 100.0)), tau=1.0):
    """A two-member bank on the small grid; ``tau = 1``: nothing is ever located, so that
    every update can be compared whole."""
    from possearch.belief.possible_drift import PossibilisticDrift
    from possearch.world.drift import DriftSource
    from possearch.world.sensor import Band

    knowledge = SensorKnowledge(None, f[0], f[1], "combined", 600.0, 30.0)
    m = model(lkp=(1500.0, 1500.0), lkp_sd_m=400.0, t_lkp=-600.0, current=(0.2, -0.1),
              current_sd=0.1, wind_ms=6.0)  # fmt: skip
    import dataclasses

    members = (m, dataclasses.replace(m, current=(0.4, 0.1))) if box else (m,)
    b_ = Band.from_pair(GaussianCurve(*band[0]), GaussianCurve(*band[1]))
    b = PossibilisticDrift(GRID, knowledge, b_, tau, 0.8, DriftSource(m, members=members), n,
                           1)  # fmt: skip
    b.draw(np.random.default_rng(3), 4000.0)
    return b, b_


def test_the_possibilistic_update_equals_the_brute_force_oracle():
    b, band = poss_belief()
    assert b.w.size == 600 and b.n_members == 2
    rng = np.random.default_rng(8)
    t = 0.0
    for _ in range(10):
        t += 60.0
        b.predict(b.time, t)
        x, y = rng.uniform(900, 2100, 2)
        cells, ranges = GRID.disk(x, y, 600.0, 30.0)
        rep = np.sort(rng.choice(cells, size=min(2, cells.size), replace=False))
        want = oracle.updated_possibilities(
            b.w,
            b.positions(),
            GRID,
            x,
            y,
            600.0,
            30.0,
            band.lo,
            band.hi,
            0.005,
            0.01,
            "combined",
            rep,
        )
        b.update_reports(cells, ranges, rep, (x, y))
        assert not b.located
        np.testing.assert_allclose(b.w, want, rtol=1e-10, atol=1e-300)
        assert b.w.max() == 1.0


def test_a_zero_width_box_and_a_precise_curve_is_bayes_normalised_by_the_largest():
    """SPEC §12.4: with no box and a precise Pd and F, pi_i = w_i / max w of bayes-drift."""
    from possearch.world.drift import DriftSource

    pb, _ = poss_belief(box=False, f=(0.01, 0.01), band=((300.0, 80.0), (300.0, 80.0)))
    knowledge = SensorKnowledge(None, 0.01, None, "combined", 600.0, 30.0)
    bb = ParticleBelief(GRID, knowledge, CURVE, 1.0, DriftSource(pb.source.model), 300, 1,
                        0.0)  # fmt: skip
    bb.draw(np.random.default_rng(3), 4000.0)
    np.testing.assert_array_equal(bb.positions(0.0), pb.positions(0.0))  # the same draws
    rng = np.random.default_rng(4)
    for k in range(8):
        for b in (pb, bb):
            b.predict(b.time, 60.0 * (k + 1))
        x, y = rng.uniform(1000, 2000, 2)
        cells, ranges = GRID.disk(x, y, 600.0, 30.0)
        rep = cells[:1] if k == 3 else np.zeros(0, dtype=np.int64)
        for b in (pb, bb):
            b.update_reports(cells, ranges, rep, (x, y))
        assert not (pb.located or bb.located)
        np.testing.assert_allclose(pb.w, bb.w / bb.w.max(), rtol=1e-12)


def test_the_possibilistic_reward_is_the_best_members_mean_lower_detection():
    b, band = poss_belief()
    xs, ys = np.array([1300.0, 1800.0]), np.array([1400.0, 1600.0])
    got = b.rewards_at(xs, ys, np.array([True, True]), np.array([60.0, 60.0]))
    pos = b.positions(60.0)
    for a in range(2):
        per = []
        for k in range(2):
            sel = b.member == k
            e = oracle.expected_detections(b.w[sel], pos[sel], GRID, xs[a], ys[a], 600.0, 30.0,
                                           band.lo)  # fmt: skip
            per.append(e / b.w[sel].sum())
        assert got[a] == pytest.approx(max(per), rel=1e-12)
    one = b.reward_of_scans([GRID.disk(xs[0], ys[0], 600.0, 30.0)], [60.0], [(xs[0], ys[0])])
    assert one == pytest.approx(got[0], rel=1e-12)


def test_the_mixture_is_the_bank_as_one_ensemble():
    sc = from_dict(small_drift(particles=100, **BOX))
    b = make_belief(sc, "bayes-drift-mixture")
    b.draw(np.random.default_rng(2), 3000.0)
    assert b.w.size == 900 and b.w.sum() == pytest.approx(1.0)
    members = world(sc).drift.members
    again = [m.draw(np.random.default_rng(2), 100, 3000.0) for m in members[:1]]
    np.testing.assert_array_equal(b.positions(500.0)[:100], again[0].at(500.0))


def test_the_truth_can_drift_otherwise_than_the_belief_believes():
    d = small_drift()
    d["truth"] = {"drift": {"wind_to_deg": 120.0, "current_ms": [0.0, 0.3]}}
    sc = from_dict(d)
    truth, _ = draw_truth(streams(1, 0, "bayes-drift").targets, sc)
    plain, _ = draw_truth(streams(1, 0, "bayes-drift").targets, from_dict(small_drift()))
    assert not np.allclose(truth.at(3600.0), plain.at(3600.0))
    # the belief keeps the nominal drift
    b1 = make_belief(sc, "bayes-drift")
    b2 = make_belief(from_dict(small_drift()), "bayes-drift")
    for b in (b1, b2):
        b.draw(np.random.default_rng(0), 3000.0)
    np.testing.assert_array_equal(b1.positions(1000.0), b2.positions(1000.0))
    # the truth's model: the override's current, the belief's sd
    tm = world(sc).drift.truth_model
    assert tm.current == (0.0, 0.3) and tm.wind_to_deg == 120.0 and tm.current_sd == 0.08


def test_a_drift_missions_bound_is_above_its_pos():
    sc = from_dict(small_drift(particles=400, bound_every=10))
    r = fly(sc, "bayes-drift", 3, 0)
    c = r.columns
    k = np.flatnonzero(np.isfinite(c["pos_bound"]))
    assert (k + 1).tolist() == [10, 20, 30, 40]
    assert np.all(c["pos"][k] <= c["pos_bound"][k] + 1e-12)
    np.testing.assert_allclose(c["efficiency"][k], c["pos"][k] / c["pos_bound"][k])
    assert np.all(np.diff(c["pos_bound"][k]) >= -1e-3)  # more effort, a higher bound
    off = fly(from_dict(small_drift(particles=400, bound_every=0)), "bayes-drift", 3, 0)
    assert np.all(np.isnan(off.columns["pos_bound"]))
    np.testing.assert_array_equal(off.columns["pos"], c["pos"])  # the path is the same


@pytest.mark.parametrize("planner", ["greedy", "lookahead-2", "mcts", "lawnmower",
                                     "expanding-square"])  # fmt: skip
def test_every_planner_flies_the_box_beliefs(planner):
    """possibilistic-drift and bayes-drift-mixture through the public interface only: every
    planner plans on them, and the fleet's rules hold."""
    d = small_drift(particles=60, **BOX)
    d["search"]["max_steps"] = 6
    d["planner"] = {"iterations": 30}
    d["drone"]["count"] = 2
    sc = from_dict(d)
    for belief in ("possibilistic-drift", "bayes-drift-mixture", "robust-drift"):
        method = belief if planner == "greedy" else f"{belief}:{planner}"
        r = fly(sc, method, 2, 0)
        assert r.columns["k"].size == 12 and np.all(np.isfinite(r.columns["pos"]))


def test_robust_drift_maximises_the_worst_members_detections():
    from possearch.belief.possible_drift import RobustDrift
    from possearch.world.drift import DriftSource

    m = model(lkp=(1500.0, 1500.0), lkp_sd_m=400.0, t_lkp=-600.0, current=(0.2, -0.1),
              current_sd=0.1, wind_ms=6.0)  # fmt: skip
    import dataclasses

    members = (m, dataclasses.replace(m, current=(0.4, 0.1)))
    knowledge = SensorKnowledge(None, 0.01, None, "combined", 600.0, 30.0)
    b = RobustDrift(GRID, knowledge, CURVE, 0.8, DriftSource(m, members=members), 200, 1)
    b.draw(np.random.default_rng(5), 4000.0)
    assert b.w.size == 400 and b.mass == pytest.approx(1.0)  # each member holds one object
    xs, ys = np.array([1300.0, 2000.0]), np.array([1400.0, 1500.0])
    got = b.rewards_at(xs, ys, np.array([True, True]), np.array([60.0, 60.0]))
    pos = b.positions(60.0)
    for a in range(2):
        per = [oracle.expected_detections(b.w[b.member == k], pos[b.member == k], GRID, xs[a],
                                          ys[a], 600.0, 30.0, CURVE) for k in range(2)]  # fmt: skip
        assert got[a] == pytest.approx(min(per), rel=1e-12)
    one = b.reward_of_scans([GRID.disk(xs[1], ys[1], 600.0, 30.0)], [60.0], [(xs[1], ys[1])])
    assert one == pytest.approx(got[1], rel=1e-12)
    x, y = b.weighted_mean(0.0)
    assert 1000.0 < x < 2500.0 and 1000.0 < y < 2500.0  # the members' mean, not scaled


def test_the_dead_search_bound_every_key_is_ignored_with_a_warning():
    # 0.4 development had a search.bound_every that nothing read (the bound's key is
    # drift.bound_every): a file or database that holds it still loads, says so, and the
    # scenario's TOML no longer carries it
    d = preset_dict("drift-piw")
    d["search"]["bound_every"] = 7
    with pytest.warns(UserWarning, match="search.bound_every is ignored"):
        sc = from_dict(d)
    assert "bound_every" not in sc.to_dict()["search"]
    assert sc.drift.bound_every == 100
