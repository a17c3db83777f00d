"""Flight plans (SPEC §11.3, issue 22): the flyable polyline, the open-loop plan, the four
formats read back by real parsers (pymavlink, gpxpy, fastkml) and the QGroundControl plan
checked field by field against its documented format."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from possearch.config.scenario import from_dict
from possearch.mission.batch import fly, fly_open_loop
from possearch.outputs.flightplan import drone_paths, flight_plans, qgc_plan, write_flight_plans
from possearch.world.build import world
from possearch.world.flight import chord_count, flyable_path, sagitta
from possearch.world.motion import ActionSet, coordinated_turn
from tests.conftest import small_dict
from tests.helpers import ROOT, cli, write_small

ORIGIN = {"origin_lon": 10.0, "origin_lat": 45.0}


def test_chord_count_by_hand():
    # v = 100 m/s, omega = 0.1 rad/s: R = 1000 m; e = 25 m allows a chord of
    # phi = 2 acos(1 - 25/1000) = 0.44728 rad; a 20 s turn is 2 rad: ceil(4.4715) = 5 chords
    assert chord_count(0.1, 20.0, 100.0, 25.0) == 5
    assert sagitta(0.1, 4.0, 100.0) == pytest.approx(1000 * (1 - math.cos(0.2)))  # 19.93 m
    assert sagitta(0.1, 4.0, 100.0) <= 25.0 < sagitta(0.1, 5.0, 100.0)  # 4 chords: 31.1 m
    assert chord_count(0.0, 300.0, 100.0, 25.0) == 1  # a straight leg is one chord
    assert chord_count(-0.1, 20.0, 100.0, 25.0) == 5  # right turns alike
    # a tolerance of a diameter or more: one chord per full turn
    assert chord_count(0.1, 20.0, 100.0, 2000.0) == 1
    assert chord_count(0.1, 2 * math.pi * 10 * 1.5, 100.0, 5000.0) == 2


@pytest.mark.parametrize("interval", [0.0, 7.0])
def test_polyline_within_the_error_of_the_arcs(interval):
    """Densely sampled true arcs lie within max_chord_error_m of their chord (oracle: the
    distance of each arc sample to the segment of its time interval), and the scan poses
    of the actions are waypoints, flagged, exactly."""
    acts = ActionSet((math.radians(-3), 0.0, math.radians(2)), (30.0, 45.0), interval)
    rng = np.random.default_rng(4)
    a = rng.integers(0, len(acts), 25)
    om, du = acts.omega[a], acts.duration[a]
    speed, err = 60.0, 25.0
    p = flyable_path((1000.0, 2000.0, 0.3), om, du, speed, acts, err)
    x, y, th = 1000.0, 2000.0, 0.3
    clock = 0.0
    worst = 0.0
    scans = []
    for w, d in zip(om, du, strict=True):
        st = acts.scan_times(float(d))
        sx, sy, _ = coordinated_turn(x, y, th, speed, w, st)
        scans += list(zip(sx, sy, strict=True))
        ts = np.linspace(0.0, d, 400)
        ax, ay, _ = coordinated_turn(x, y, th, speed, w, ts)
        for tx, px, py in zip(clock + ts, ax, ay, strict=True):
            i = min(int(np.searchsorted(p.time_s, tx, side="right")), len(p) - 1)
            a0, a1 = p.xy[i - 1], p.xy[i]
            seg = a1 - a0
            u = np.clip(np.dot([px, py] - a0, seg) / max(np.dot(seg, seg), 1e-300), 0, 1)
            worst = max(worst, float(np.hypot(*(a0 + u * seg - [px, py]))))
        x, y, th = coordinated_turn(x, y, th, speed, w, d)
        clock += float(d)
    assert worst <= err + 1e-6
    np.testing.assert_allclose(p.xy[p.scan], np.asarray(scans), atol=1e-6)
    assert p.time_s[-1] == pytest.approx(float(du.sum()))
    assert np.all(np.diff(p.time_s) > 0)


def test_open_loop_sees_nothing_and_is_reproducible(small):
    a = fly_open_loop(small, "possibilistic", seed=0, steps=12)
    b = fly_open_loop(small, "possibilistic", seed=0, steps=12)
    assert int(a.columns["n_reports"].sum()) == 0
    assert a.targets.shape == (0, 2)
    np.testing.assert_array_equal(a.columns["x_m"], b.columns["x_m"])
    # the configured start, not a jittered one
    np.testing.assert_array_equal(a.starts, world(small).start_poses())
    # only negative information: no cell's presence rose above the prior's, and every
    # cell within 600 m of a scan pose (Pd >= 0.98 on both band curves) fell
    from possearch.methods import make_belief, parse_method

    prior = make_belief(small, parse_method("possibilistic")).presence_map()
    after = a.belief.presence_map()
    assert np.all(after <= prior + 1e-12)
    g = world(small).grid
    seen = np.unique(np.concatenate([g.disk(x, y, 600.0, 0.0)[0]
                                     for x, y in a.paths[0][1:]]))  # fmt: skip
    assert np.all(after[seen] < prior[seen])


def placed(**over):
    d = small_dict()
    d["area"].update(ORIGIN)
    for k, v in over.items():
        d.setdefault(k, {}).update(v)
    return from_dict(d)


def test_formats_read_back_by_real_parsers(tmp_path):
    import gpxpy  # the parsers are test dependencies (pyproject's "test" extra)
    from fastkml import kml
    from pymavlink import mavwp

    sc = placed(drone={"scan_interval_s": 0.0})
    res = fly_open_loop(sc, "bayes-true", steps=15)
    (plan,) = flight_plans(res, sc)
    names = write_flight_plans(tmp_path, [plan])
    assert names == ["mission.plan", "mission.waypoints", "mission.kml", "mission.gpx"]
    n = plan.lon.size
    # pymavlink's loader: home + every waypoint, commands, frames, coordinates to 1e-7 deg
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(tmp_path / "mission.waypoints")) == n + 1
    wps = [loader.wp(i) for i in range(loader.count())]
    assert [w.command for w in wps] == [16] * (n + 1)
    assert [w.frame for w in wps] == [0] + [3] * n
    assert wps[0].current == 1 and all(w.current == 0 for w in wps[1:])
    np.testing.assert_allclose([w.x for w in wps[1:]], plan.lat, atol=1e-7)
    np.testing.assert_allclose([w.y for w in wps[1:]], plan.lon, atol=1e-7)
    assert (wps[0].x, wps[0].y) == pytest.approx((plan.home[1], plan.home[0]), abs=1e-7)
    assert {w.z for w in wps[1:]} == {100.0}  # sensor.altitude_m = 0: the 100 m default
    # gpxpy: one track of home + waypoints, waypoints as wpt
    g = gpxpy.parse((tmp_path / "mission.gpx").read_text())
    assert len(g.tracks) == 1 and len(g.tracks[0].segments) == 1
    pts = g.tracks[0].segments[0].points
    assert len(pts) == n + 1 and len(g.waypoints) == n + 1
    np.testing.assert_allclose([q.longitude for q in pts[1:]], plan.lon, atol=1e-7)
    np.testing.assert_allclose([q.latitude for q in g.waypoints[1:]], plan.lat, atol=1e-7)
    # fastkml: the path LineString, the area polygon, the waypoint points
    doc = kml.KML.from_string((tmp_path / "mission.kml").read_bytes()).features[0]
    by = {f.name: f for f in doc.features}
    line = np.asarray(by["path"].geometry.coords)
    assert line.shape == (n + 1, 3)
    np.testing.assert_allclose(line[1:, 0], plan.lon, atol=1e-7)
    np.testing.assert_allclose(line[1:, 1], plan.lat, atol=1e-7)
    area = np.asarray(by["area"].geometry.exterior.coords)[:, :2]
    np.testing.assert_allclose(area, plan.area[0], atol=1e-7)
    assert len(by["waypoints"].features) == n + 1


def test_qgc_plan_field_by_field(tmp_path):
    """QGroundControl's documented plan format (docs: 'Plan File Format'): top level
    fileType / version / groundStation / mission / geoFence / rallyPoints; mission version 2
    with SimpleItem waypoints; geofence version 2 with polygons of [lat, lon] vertices."""
    sc = placed(plan={"altitude_m": 120.0, "firmware": "px4"})
    res = fly_open_loop(sc, "possibilistic", steps=10)
    (p,) = flight_plans(res, sc)
    write_flight_plans(tmp_path, [p])
    doc = json.loads((tmp_path / "mission.plan").read_text())
    assert doc == qgc_plan(p)
    assert (doc["fileType"], doc["version"], doc["groundStation"]) == ("Plan", 1, "QGroundControl")
    m = doc["mission"]
    assert m["version"] == 2 and m["firmwareType"] == 12 and m["vehicleType"] == 1
    assert m["cruiseSpeed"] == sc.drone.speed_mps
    assert m["plannedHomePosition"] == pytest.approx([p.home[1], p.home[0], 0.0], abs=1e-8)
    assert len(m["items"]) == p.lon.size
    for n, item in enumerate(m["items"], start=1):
        assert item["type"] == "SimpleItem" and item["command"] == 16 and item["frame"] == 3
        assert item["doJumpId"] == n and item["autoContinue"] is True
        pr = item["params"]
        assert pr[:3] == [0, 0, 0] and pr[3] is None and pr[6] == 120.0
        assert pr[4] == pytest.approx(p.lat[n - 1], abs=1e-8)
        assert pr[5] == pytest.approx(p.lon[n - 1], abs=1e-8)
    fence = doc["geoFence"]
    assert fence["version"] == 2 and fence["circles"] == []
    (poly,) = fence["polygons"]
    assert poly["inclusion"] is True and len(poly["polygon"]) == len(p.area[0]) - 1
    # the vertices are [lat, lon]: the south-west corner, the origin, is one of them
    corner = np.abs(np.asarray(poly["polygon"]) - [45.0, 10.0]).max(axis=1)
    assert corner.min() <= 1e-8
    assert doc["rallyPoints"] == {"version": 2, "points": [[*m["plannedHomePosition"][:2], 120.0]]}


def test_waypoints_follow_the_flown_path(small):
    """The plan of a flown mission: its scan-pose waypoints are the mission's recorded poses
    (in lon/lat through the placement: compared in metres after the round trip)."""
    sc = placed()
    res = fly(sc, "possibilistic", seed=3, steps=20)
    (path,) = drone_paths(res, sc)
    np.testing.assert_array_equal(path.xy[path.scan], res.paths[0][1:])
    (p,) = flight_plans(res, sc)
    frame = world(sc).placement
    x, y = frame.to_local(p.lon[path.scan[1:]], p.lat[path.scan[1:]])
    np.testing.assert_allclose(np.column_stack([x, y]), res.paths[0][1:], atol=2e-3)  # 1e-8 deg


def test_placement_corner_and_axes():
    """The origin is the south-west corner; x runs east along the UTM grid (at 10 E in zone
    32 the grid's north is 0.7 degrees off true north: checked by the inverse transform)."""
    sc = placed()
    f = world(sc).placement
    lon, lat = f.to_lonlat([0.0, 0.0], [0.0, 0.0])
    assert (lon[0], lat[0]) == pytest.approx((10.0, 45.0), abs=1e-9)
    assert f.epsg == 32632
    x, y = f.to_local(10.0, 45.0)
    assert (float(x), float(y)) == pytest.approx((0.0, 0.0), abs=1e-6)


def test_cli_plan_and_run(tmp_path):
    cfg = write_small(tmp_path / "c.toml", area=dict(ORIGIN), search={"max_steps": 8})
    r = cli("plan", "--config", str(cfg), "--out", str(tmp_path / "p"))
    assert r.returncode == 0, r.stderr
    assert sorted(x.name for x in (tmp_path / "p").iterdir()) == [
        "mission.gpx", "mission.kml", "mission.plan", "mission.waypoints"]  # fmt: skip
    assert "waypoints" in r.stdout
    # a fleet: one file set per drone
    cfg2 = write_small(tmp_path / "f.toml", area=dict(ORIGIN), search={"max_steps": 4},
                       drone={"count": 2})  # fmt: skip
    r = cli("plan", "--config", str(cfg2), "--out", str(tmp_path / "f"), "--quiet")
    assert r.returncode == 0, r.stderr
    assert {x.name for x in (tmp_path / "f").iterdir()} == {
        f"mission-{i}{s}" for i in (0, 1) for s in (".plan", ".waypoints", ".kml", ".gpx")
    }
    # run writes the flown path's files beside its own
    r = cli("run", "--config", str(cfg), "--out", str(tmp_path / "r"), "--no-figures",
            "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "r" / "mission.waypoints").read_text().startswith("QGC WPL 110\n")
    # no placement: one line naming the keys, before any flying
    bare = write_small(tmp_path / "b.toml")
    r = cli("plan", "--config", str(bare), "--out", str(tmp_path / "b"))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "area.origin_lon" in r.stderr
    assert not (tmp_path / "b").exists()
    r = cli("plan", "--config", str(cfg), "--set", "area.origin_lat=100", "--out",
            str(tmp_path / "c"))  # fmt: skip
    assert r.returncode == 2 and "area.origin_lat" in r.stderr and r.stderr.count("\n") == 1


def test_lake_plan_fence_is_the_lake(tmp_path):
    import shapely.geometry

    r = cli("plan", "--config", str(ROOT / "examples/lake/config.toml"), "--steps", "6",
            "--out", str(tmp_path / "lake"), "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "lake" / "mission.plan").read_text())
    poly, *exclusions = doc["geoFence"]["polygons"]
    assert poly["inclusion"] is True and exclusions and not any(e["inclusion"] for e in exclusions)
    # the no-fly zone (and the land, with stay_over_active) lies in the exclusions
    zone = json.loads((ROOT / "examples/lake/no_fly.geojson").read_text())["geometry"]
    out = shapely.union_all([shapely.Polygon([(v[1], v[0]) for v in e["polygon"]])
                             for e in exclusions])  # fmt: skip
    assert out.buffer(1e-6).contains(shapely.geometry.shape(zone))
    lake = json.loads((ROOT / "examples/lake/area.geojson").read_text())
    shape = shapely.geometry.shape(lake["features"][0]["geometry"] if "features" in lake
                                   else lake)  # fmt: skip
    outer = np.asarray(shape.exterior.coords)[:-1]
    np.testing.assert_allclose([[v[1], v[0]] for v in poly["polygon"]], outer, atol=1e-8)


def test_plan_config_rules():
    d = copy.deepcopy(small_dict())
    d["area"]["origin_lon"] = 10.0
    with pytest.raises(Exception, match="area.origin_lat: missing"):
        from_dict(d)
    d = copy.deepcopy(small_dict())
    d["plan"] = {"max_chord_error_m": 0.0}
    with pytest.raises(Exception, match="plan.max_chord_error_m"):
        from_dict(d)
    d["plan"] = {"firmware": "betaflight"}
    with pytest.raises(Exception, match="plan.firmware"):
        from_dict(d)
