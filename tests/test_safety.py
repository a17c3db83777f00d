"""Safe by default (issue 34, SPEC §11.3 as amended): no path possearch plans, flies or writes
enters a no-fly zone under the default settings, whatever the planner; the arc flown, not
only the chords written, keeps out; a drone with no clear action holds and the mission says
so; ``spec`` admissibility with zones and a home nobody can reach are refused in one line.

The flight-plan checks read the written ``mission.waypoints`` back with pymavlink and test
the legs with shapely in longitude / latitude, not with possearch's own geometry."""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely
from pymavlink import mavwp

from possearch.config.load import load_config
from possearch.config.scenario import from_dict
from possearch.errors import ConfigError
from possearch.mission.batch import fly, fly_open_loop
from possearch.outputs.flightplan import drone_paths
from possearch.world.airspace import cells_geometry
from possearch.world.build import admissibility, world
from possearch.world.motion import coordinated_turn
from tests.conftest import small_dict
from tests.helpers import ROOT, cli

ORIGIN = ["area.origin_lon=10", "area.origin_lat=45"]


def zone_file(tmp_path, boxes, name="zone.geojson"):
    """GeoJSON zones in lon/lat from boxes ``(x0, y0, x1, y1)`` (or rings of ``(x, y)``) in
    the paper area's metres (placed at 10 E, 45 N); returns the file and the zones as a
    lon/lat shapely geometry."""
    sc = load_config("paper", None, ORIGIN)
    geo = world(sc).placement
    polys = []
    for box in boxes:
        if len(box) == 4 and not isinstance(box[0], tuple):
            x0, y0, x1, y1 = box
            box = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        xs, ys = zip(*box, box[0], strict=True)
        lon, lat = geo.to_lonlat(list(xs), list(ys))
        polys.append([[[float(a), float(b)] for a, b in zip(lon, lat, strict=True)]])
    doc = {"type": "MultiPolygon", "coordinates": polys}
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path, shapely.geometry.shape(doc)


def legs_inside(waypoints, zones) -> float:
    """The length (degrees) of the waypoint file's legs inside the zones, read by pymavlink."""
    wp = mavwp.MAVWPLoader()
    wp.load(str(waypoints))
    pts = [(wp.wp(i).y, wp.wp(i).x) for i in range(1, wp.count())]  # item 0: home
    assert len(pts) > 10
    return shapely.LineString(pts).intersection(zones).length


def plan_and_check(tmp_path, zones_path, zones, *sets, method="possibilistic", steps=60):
    out = tmp_path / f"plan-{method.replace(':', '-')}"
    r = cli("plan", *sum((["--set", s] for s in [*ORIGIN, *sets]), []),
            "--set", f"area.no_fly_file='{zones_path}'", "--method", method,
            "--steps", str(steps), "--out", str(out), "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    files = sorted(out.glob("mission*.waypoints"))
    assert files
    for f in files:
        assert legs_inside(f, zones) == 0.0, (method, f.name)
    return out


# -- the case of the issue: a 20 km x 10 km zone straight ahead of the start ---------------------
AHEAD = [(40_000, 30_000, 60_000, 40_000)]


@pytest.mark.parametrize("method", ["possibilistic", "bayes-true", "possibilistic:lookahead-2",
                                    "bayes-true:mcts", "possibilistic:lawnmower"])  # fmt: skip
def test_plan_under_the_defaults_never_enters_the_zone_ahead(tmp_path, method):
    """0.3 flew 22 km inside this zone under the default admissibility."""
    path, zones = zone_file(tmp_path, AHEAD)
    plan_and_check(tmp_path, path, zones, "planner.iterations=50", method=method)


def test_run_fleet_endurance_and_a_zone_round_home_under_the_defaults(tmp_path):
    """possearch run with two drones, an endurance and a zone near home: every drone's
    written legs stay out, every drone comes home, the return starts late, not at k = 9."""
    path, zones = zone_file(tmp_path, [*AHEAD, (44_000, 2_000, 56_000, 6_000)])
    out = tmp_path / "run"
    sets = [*ORIGIN, f"area.no_fly_file='{path}'", "drone.count=2", "drone.endurance_s=8700"]
    r = cli("run", *sum((["--set", s] for s in sets), []), "--out", str(out), "--quiet",
            "--no-figures")  # fmt: skip
    assert r.returncode == 0, r.stderr
    for f in sorted(out.glob("mission*.waypoints")):
        assert legs_inside(f, zones) == 0.0, f.name
    s = json.loads((out / "summary.json").read_text())
    assert s["endurance"]["all_home"] and not s["endurance"]["endurance_exceeded"]
    assert not s["airspace_blocked"]
    assert min(d["return_started_s"] for d in s["per_drone"]) > 3_000.0


def test_a_zone_over_most_of_the_area_under_the_defaults(tmp_path):
    """Zones cover all but a corridor round the start: the drone keeps to what is left."""
    u = [(0, 0), (30_000, 0), (30_000, 20_000), (70_000, 20_000), (70_000, 0), (100_000, 0),
         (100_000, 100_000), (0, 100_000)]  # fmt: skip
    path, zones = zone_file(tmp_path, [u])
    plan_and_check(tmp_path, path, zones, steps=80)


def test_the_defaults_choose_reachable_with_zones_and_spec_without(tmp_path):
    path, _ = zone_file(tmp_path, AHEAD)
    zoned = load_config("paper", None, [*ORIGIN, f"area.no_fly_file='{path}'"])
    assert zoned.planner.admissibility == "auto" and admissibility(zoned) == "reachable"
    plain = load_config("paper", None, [])
    assert admissibility(plain) == "spec"
    with pytest.raises(ConfigError, match="planner.admissibility: 'spec' with no-fly zones"):
        load_config("paper", None, [*ORIGIN, f"area.no_fly_file='{path}'",
                                    'planner.admissibility="spec"'])  # fmt: skip


# -- the arc flown, not only the chords --------------------------------------------------------
def dense_arcs(res, sc, per_step=200):
    """The flown coordinated-turn arcs of a mission, sampled ``per_step`` times an action."""
    c = res.columns
    out = []
    for i in range(res.n_drones):
        x, y, th = res.starts[i]
        rows = np.flatnonzero((c["drone"] == i) & (res.phase < 2) if res.phase.size
                              else c["drone"] == i)  # fmt: skip
        pts = [(x, y)]
        for r in rows.tolist():
            om, du = float(c["turn_rate_rad_s"][r]), float(c["duration_s"][r])
            if du == 0.0:
                continue
            t = np.linspace(0.0, du, per_step + 1)[1:]
            xs, ys, ths = coordinated_turn(x, y, th, sc.drone.speed_mps, om, t)
            pts += list(zip(xs.tolist(), ys.tolist(), strict=True))
            x, y, th = float(xs[-1]), float(ys[-1]), float(ths[-1])
        out.append(np.asarray(pts))
    return out


def test_the_lake_arcs_stay_over_water_under_the_defaults():
    """0.3's lake mission: the chords cleared the land but step 28's arc went 11.1 m in.
    Under the defaults (auto = reachable with the land as zones) neither does."""
    sc = load_config(None, ROOT / "examples/lake/config.toml",
                     ["planner.stay_over_active=true"])  # fmt: skip
    g = world(sc).grid
    land = cells_geometry(~g.active.reshape(g.ny, g.nx), g.cell_m)
    for run in range(6):  # b68c37b with reachable: run 5's arc went 7.7 m over land
        res = fly(sc, "possibilistic", seed=0, run=run)
        (chords,) = drone_paths(res, sc)
        assert not shapely.LineString(chords.xy).intersects(land)
        (arc,) = dense_arcs(res, sc, per_step=400)
        # the samples of the arc, and the sagitta between them (< 1 mm at 400 a step)
        assert not shapely.LineString(arc).intersects(land), run


def test_grown_zones_hold_every_arc_a_greedy_mission_flies(tmp_path):
    """With a coarse chord error (400 m) the arcs bulge far from their chords: the zone
    grown by it keeps the arcs out (the test would fail on chords against the bare zone)."""
    d = small_dict()
    m = np.zeros((18, 20), dtype=bool)
    m[7:11, 6:14] = True
    np.save(tmp_path / "zone.npy", m)
    d["area"]["no_fly_file"] = str(tmp_path / "zone.npy")
    d["drone"].update(start_jitter_m=1000.0, start_jitter_deg=30.0)
    d["plan"] = {"max_chord_error_m": 400.0}
    d["search"]["max_steps"] = 30
    sc = from_dict(d)
    zone = shapely.box(6000, 7000, 14000, 11000)
    for run in range(3):
        res = fly(sc, "bayes-true", seed=2, run=run)
        (arc,) = dense_arcs(res, sc)
        assert not shapely.LineString(arc).intersects(zone), run


# -- a drone with nowhere to go ----------------------------------------------------------------
def boxed_in(tmp_path, **drone):
    """The small area with a zone across it 200 m ahead of the start (heading north)."""
    d = small_dict()
    m = np.zeros((18, 20), dtype=bool)
    m[1:, :] = True  # everything north of y = 1 km
    np.save(tmp_path / "wall.npy", m)
    d["area"]["no_fly_file"] = str(tmp_path / "wall.npy")
    d["drone"].update(start_x_m=10_000.0, start_y_m=800.0, **drone)
    d["search"]["max_steps"] = 5
    return from_dict(d)


def test_a_drone_with_no_clear_action_holds_and_says_so(tmp_path):
    sc = boxed_in(tmp_path)
    res = fly_open_loop(sc, "possibilistic")
    assert res.phase.tolist() == [3] * 5  # blocked from the first step: no action flown
    assert np.all(res.columns["duration_s"] == 0.0)
    out = tmp_path / "run"
    cfg = tmp_path / "boxed.toml"
    import tomli_w

    cfg.write_text(tomli_w.dumps(sc.to_dict()))
    r = cli("run", "--config", str(cfg), "--out", str(out), "--quiet", "--no-figures")
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["airspace_blocked"] is True
    assert "blocked" in (out / "steps.csv").read_text()


class StraightOn:
    """A planner from outside that always flies straight on (0 deg/s for 120 s), whatever
    lies ahead."""

    def plan(self, view, rng):
        from possearch.planning.base import Plan

        return Plan(9, 1)


def test_the_gate_overrules_a_planner_that_flies_into_a_zone(tmp_path):
    """Whatever a planner asks, the stepper flies only actions clear of the zones."""
    from possearch.methods import _PLANNERS, register_planner

    register_planner("straight-on", lambda sc, name: StraightOn())
    try:
        d = small_dict()
        m = np.zeros((18, 20), dtype=bool)
        m[6:9, 8:12] = True  # x 8..12 km, y 6..9 km: straight ahead of the start (10 km, 0)
        np.save(tmp_path / "z.npy", m)
        d["area"]["no_fly_file"] = str(tmp_path / "z.npy")
        d["search"]["max_steps"] = 6
        sc = from_dict(d)
        res = fly(sc, "possibilistic:straight-on", seed=0, run=0)
        (arc,) = dense_arcs(res, sc)
        assert not shapely.LineString(arc).intersects(shapely.box(8000, 6000, 12000, 9000))
        assert (res.columns["turn_rate_rad_s"] != 0.0).any()  # overruled
    finally:
        _PLANNERS.pop("straight-on", None)


# -- home ---------------------------------------------------------------------------------------
def test_a_home_inside_a_zone_or_out_of_reach_is_refused(tmp_path):
    d = small_dict()
    m = np.zeros((18, 20), dtype=bool)
    m[7:11, 6:14] = True
    np.save(tmp_path / "zone.npy", m)
    d["area"]["no_fly_file"] = str(tmp_path / "zone.npy")
    d["drone"].update(endurance_s=7200.0, home_x_m=8000.0, home_y_m=9000.0)
    with pytest.raises(ConfigError, match=r"drone.home_x_m: home inside a no-fly zone"):
        from_dict(d)
    d = small_dict()
    d["drone"].update(endurance_s=7200.0, home_x_m=500_000.0, home_y_m=0.0)
    with pytest.raises(ConfigError, match=r"drone.home_x_m: home is 490.0 km from a start"):
        from_dict(d)
    d["drone"].update(endurance_s=1e6)  # the same home within a long endurance is fine
    from_dict(d)


def test_a_home_walled_off_by_zones_is_refused(tmp_path):
    d = small_dict()
    m = np.zeros((18, 20), dtype=bool)
    m[10:17, 10:17] = True
    m[12:15, 12:15] = False  # a hole in the zone, home in it
    np.save(tmp_path / "ring.npy", m)
    d["area"]["no_fly_file"] = str(tmp_path / "ring.npy")
    d["drone"].update(endurance_s=7200.0, home_x_m=13_500.0, home_y_m=13_500.0)
    with pytest.raises(ConfigError, match="drone.home_x_m: no way clear of the no-fly zones"):
        from_dict(d)


# -- counts with a bound, checked before any work (issue 34.7) -------------------------------
@pytest.mark.parametrize("args", [
    ["plan", "--steps", "99999999999999999999"],
    ["run", "--steps", "99999999999999999999"],
    ["run", "--set", "search.max_steps=200000"],
    ["plan", *sum((["--set", s] for s in ORIGIN), []), "--set", "plan.max_chord_error_m=1e-12"],
    ["plan", *sum((["--set", s] for s in ORIGIN), []), "--steps", "99999"],
])  # fmt: skip
def test_counts_over_their_bound_are_one_line_before_any_work(tmp_path, args):
    import time

    out = tmp_path / "never"
    t0 = time.monotonic()
    r = cli(*args, "--out", str(out), timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "out of range" in r.stderr or "waypoints" in r.stderr, r.stderr
    assert time.monotonic() - t0 < 30.0  # refused, not flown (0.3 ran until killed)
    assert not out.exists()


def test_the_waypoint_bound_holds_the_plans_written():
    from possearch.config.schema import MAX_WAYPOINTS
    from possearch.world.flight import waypoints_bound

    sc = load_config("paper", None, [*ORIGIN, "plan.max_chord_error_m=2"])
    bound = waypoints_bound(world(sc).actions, sc.drone.speed_mps, 2.0, 30)
    res = fly_open_loop(sc, "possibilistic", steps=30)
    (path,) = drone_paths(res, sc)
    assert len(path.xy) <= bound < MAX_WAYPOINTS  # the plan's points: start + legs
    # the bound is reached: 30 of the action cut into the most chords
    from possearch.world.flight import chord_count, flyable_path

    acts = world(sc).actions
    pairs = zip(acts.omega.tolist(), acts.duration.tolist(), strict=True)
    counts = [chord_count(om, du, sc.drone.speed_mps, 2.0) for om, du in pairs]
    a = int(np.argmax(counts))
    worst = flyable_path((50_000.0, 0.0, 1.5), np.full(30, acts.omega[a]),
                         np.full(30, acts.duration[a]), sc.drone.speed_mps, acts, 2.0)  # fmt: skip
    assert len(worst.xy) == bound


# -- one altitude convention (issue 34.9) -------------------------------------------------------
def test_home_is_on_the_ground_in_all_four_files(tmp_path):
    import xml.etree.ElementTree as ET

    import gpxpy

    out = tmp_path / "p"
    r = cli("plan", *sum((["--set", s] for s in ORIGIN), []), "--steps", "5", "--out",
            str(out), "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    plan = json.loads((out / "mission.plan").read_text())
    homes = {"plan": plan["mission"]["plannedHomePosition"][2]}
    wp = mavwp.MAVWPLoader()
    wp.load(str(out / "mission.waypoints"))
    homes["waypoints"] = wp.wp(0).z
    gpx = gpxpy.parse((out / "mission.gpx").read_text())
    homes["gpx wpt"] = gpx.waypoints[0].elevation
    homes["gpx trkpt"] = gpx.tracks[0].segments[0].points[0].elevation
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    root = ET.fromstring((out / "mission.kml").read_text())
    for pm in root.iter("{http://www.opengis.net/kml/2.2}Placemark"):
        name = pm.find("k:name", ns).text
        line = pm.find("k:LineString/k:coordinates", ns)
        point = pm.find("k:Point/k:coordinates", ns)
        if name == "path":
            homes["kml path"] = float(line.text.split()[0].split(",")[2])
            assert float(line.text.split()[1].split(",")[2]) == 100.0  # the waypoints' 100 m
        elif name == "home":
            homes["kml home"] = float(point.text.split(",")[2])
    assert homes == dict.fromkeys(homes, 0.0) and len(homes) == 6, homes


def test_a_live_drone_told_it_is_boxed_in_gets_done_not_an_action_into_the_zone(tmp_path):
    """possearch live: the vehicle reports a pose from which every action meets the zone;
    its plan answers done (blocked), never an action through the zone."""
    from possearch.live.protocol import parse
    from possearch.live.session import LiveMission

    sc = boxed_in(tmp_path)
    live = LiveMission(sc, "possibilistic", 0)

    def send(msg):
        return live.handle(parse(json.dumps(msg).encode(), 10_000))

    send({"type": "pose", "t": 0.0, "x_m": 10_000.0, "y_m": 800.0, "heading_deg": 90.0})
    reply = send({"type": "plan", "id": 1})
    assert reply["type"] == "done" and "no-fly" in reply["reason"], reply
    assert live.mission.airspace_blocked


def test_workers_and_a_serial_link_that_fails_are_one_line_before_anything_is_written(tmp_path):
    out = tmp_path / "never"
    r = cli("experiment", "--workers", "100000", "--out", str(out))
    assert r.returncode == 2 and "--workers: out of range" in r.stderr and not out.exists()
    r = cli("live", *sum((["--set", s] for s in ORIGIN), []), "--mavlink",
            "/dev/ttyUSB-none,57600", "--out", str(out))  # fmt: skip
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--mavlink" in r.stderr, r.stderr
    assert not out.exists()
