"""Endurance and the return home (SPEC §11.3, issue 22): the return bound holds for the
return policy, missions end home within one turn radius inside the endurance, with and
without a no-fly zone, for every planner."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import shapely

from possearch.config.presets import preset_dict
from possearch.config.scenario import from_dict
from possearch.mission.batch import fly
from possearch.outputs import fly_and_write
from possearch.outputs.flightplan import drone_paths
from possearch.planning.homing import return_action
from possearch.world.build import world
from possearch.world.endurance import HOME, RETURN, SEARCH, Homing
from possearch.world.motion import coordinated_turn
from tests.conftest import small_dict


def fly_home(h: Homing, x: float, y: float, th: float, limit: int = 2000) -> float:
    """The return policy flown from a pose: the flight time until home is within r."""
    t = 0.0
    for _ in range(limit):
        if h.arrived(x, y):
            return t
        a = return_action(h, h.grid, x, y, th)
        om, du = float(h.actions.omega[a]), float(h.actions.duration[a])
        if h.airspace is not None:
            assert h.airspace.clear(x, y, th)[a]
        x, y, th = (float(v) for v in coordinated_turn(x, y, th, h.speed, om, du))
        t += du
    return math.inf


def paper_zone(tmp_path, **sets) -> tuple:
    """The paper preset with a 20 km x 10 km zone in the middle (a .npy cell mask)."""
    d = preset_dict("paper")
    m = np.zeros((90, 100), dtype=bool)
    m[40:50, 40:60] = True  # x 40..60 km, y 40..50 km
    np.save(tmp_path / "zone.npy", m)
    d["area"]["no_fly_file"] = str(tmp_path / "zone.npy")
    for section, values in sets.items():
        d.setdefault(section, {}).update(values)
    return from_dict(d), shapely.box(40_000, 40_000, 60_000, 50_000)


@pytest.mark.parametrize("zoned", [False, True])
def test_the_bound_holds_for_the_return_policy(tmp_path, zoned):
    """From 300 random poses of the paper area (outside the zone), the return policy gets
    home within the bound B = (d + (pi + 2) r) / v + T_max of the module's docstring."""
    sc, zone = paper_zone(tmp_path) if zoned else (from_dict(preset_dict("paper")), None)
    w = world(sc)
    home = (50_000.0, 2_000.0)
    h = Homing(w.grid, home, w.actions, sc.drone.speed_mps, w.airspace)
    rng = np.random.default_rng(11)
    worst = 0.0
    n = 0
    while n < 300:
        x, y = rng.uniform(0, 100_000), rng.uniform(0, 90_000)
        if zone is not None and zone.buffer(h.radius).contains(shapely.Point(x, y)):
            continue  # the bound is for poses a search action may end at: clear of the zone
        th = rng.uniform(-math.pi, math.pi)
        t = fly_home(h, x, y, th)
        b = float(h.bound_s(np.array([x]), np.array([y]))[0])
        worst = max(worst, t / b)
        n += 1
    assert worst <= 1.0


def endurance_dict(**drone):
    d = small_dict()
    d["drone"].update({"endurance_s": 2400.0, "reserve_s": 120.0, **drone})
    d["search"]["max_steps"] = 200
    return d


def test_a_mission_ends_home_within_its_endurance(tmp_path):
    sc = from_dict(endurance_dict())
    res = fly(sc, "possibilistic", seed=0, run=0)
    ph = res.phase
    assert ph[0] == SEARCH and ph[-1] == HOME and set(ph.tolist()) == {SEARCH, RETURN, HOME}
    assert np.all(np.diff(ph) >= 0)  # search, then return, then home, never back
    assert res.n_steps == 200  # held rows to the last step, for experiments
    home = ph == HOME
    assert home.sum() > 100  # the endurance ended the search early
    # home: no time passes, no action, the pose held
    assert np.all(res.columns["duration_s"][home] == 0.0)
    assert np.unique(res.columns["time_s"][home]).size == 1
    h = Homing(world(sc).grid, tuple(res.starts[0, :2]), world(sc).actions, 20.0)
    end = (res.columns["x_m"][-1], res.columns["y_m"][-1])
    assert math.dist(end, res.starts[0, :2]) <= h.radius
    assert res.time_home_s[0] == res.columns["time_s"][-1] <= 2400.0 - 120.0
    fly_and_write(sc, "possibilistic", 0, tmp_path / "run", figures=False)
    head = (tmp_path / "run" / "steps.csv").read_text().splitlines()
    col = head[0].split(",").index("phase")
    assert {line.split(",")[col] for line in head[1:]} == {"search", "return", "home"}
    s = json.loads((tmp_path / "run" / "summary.json").read_text())["endurance"]
    assert s["endurance_exceeded"] is False and s["all_home"] is True
    assert s["drones"][0]["time_home_s"] == res.time_home_s[0]


def test_a_configured_home_and_a_fleet():
    d = endurance_dict(count=2, home_x_m=10_000.0, home_y_m=9_000.0)
    sc = from_dict(d)
    res = fly(sc, "bayes-true", seed=2, run=0)
    held = 0
    for i in range(2):
        rows = res.columns["drone"] == i
        xy = np.column_stack([res.columns["x_m"][rows], res.columns["y_m"][rows]])
        assert res.time_home_s[i] is not None and res.time_home_s[i] <= 2400.0 - 120.0
        assert math.dist(xy[-1], (10_000.0, 9_000.0)) <= 20.0 / math.radians(0.4)  # r
        home_rows = np.flatnonzero(res.phase[rows] == HOME)
        # a drone home first holds its pose (no time passes) until the other is home too
        for j in home_rows:
            assert np.array_equal(xy[j], xy[home_rows[0] - 1])
            assert res.columns["time_s"][rows][j] == res.time_home_s[i]
        held += home_rows.size
    assert held > 0


@pytest.mark.parametrize("method", ["bayes-true", "bayes-true:lookahead-2", "bayes-true:mcts",
                                    "possibilistic:lawnmower"])  # fmt: skip
def test_zone_endurance_and_reachable_every_planner(tmp_path, method):
    """The issue's check, on 3 jittered runs per planner here (benchmarks/airspace.py flies
    100): the paper preset, the 20 x 10 km zone in the middle, an endurance that ends the
    search early, reachable admissibility: no polyline meets the zone, every drone home
    within one turn radius, flight time within endurance - reserve."""
    sc, zone = paper_zone(
        tmp_path,
        drone={"endurance_s": 9000.0, "reserve_s": 300.0, "start_jitter_m": 5000.0,
               "start_jitter_deg": 30.0},
        planner={"admissibility": "reachable", "iterations": 100},
    )  # fmt: skip
    for run in range(3):
        res = fly(sc, method, seed=0, run=run)
        (path,) = drone_paths(res, sc)
        assert not shapely.LineString(path.xy).intersects(zone), run
        h = Homing(world(sc).grid, tuple(res.starts[0, :2]), world(sc).actions, 30.0)
        assert h.arrived(res.columns["x_m"][-1], res.columns["y_m"][-1]), run
        assert res.time_home_s[0] is not None and res.time_home_s[0] <= 9000.0 - 300.0
        assert res.phase[-1] == HOME  # home before the last step


def test_endurance_errors():
    d = endurance_dict(reserve_s=2400.0)
    with pytest.raises(Exception, match="drone.reserve_s: not below drone.endurance_s"):
        from_dict(d)
    d = endurance_dict(home_x_m=1000.0)
    with pytest.raises(Exception, match="drone.home_y_m: missing"):
        from_dict(d)
    d = endurance_dict(home_lon=10.0, home_lat=45.0)
    with pytest.raises(Exception, match="drone.home_lon: needs the area on the Earth"):
        from_dict(d)


def test_an_experiment_with_endurance_reports_it(tmp_path):
    """Missions that end home early still have every step (held), so an experiment runs
    and its report gives the flight time, the share home and the runs over the budget."""
    from tests.helpers import cli, write_small

    cfg = write_small(tmp_path / "c.toml", drone={"endurance_s": 1500.0, "reserve_s": 60.0},
                      search={"max_steps": 60})  # fmt: skip
    r = cli("experiment", "--config", str(cfg), "--methods", "possibilistic,bayes-true",
            "--runs", "3", "--workers", "1", "--out", str(tmp_path / "e"), "--no-figures",
            "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    report = (tmp_path / "e" / "report.md").read_text()
    assert "## Endurance and the return home" in report
    rows = [ln for ln in report.splitlines() if ln.startswith("| possibilistic |")
            or ln.startswith("| bayes-true |")]  # fmt: skip
    endurance_rows = [ln for ln in rows if ln.endswith(" of 3 |")]
    assert len(endurance_rows) == 2
    for ln in endurance_rows:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        assert cells[3] == "100%" and cells[4] == "0 of 3"
        assert float(cells[1].split()[0]) * 3600 <= 1440.0 + 36.0  # 0.01 h rounding
