"""No-fly zones (SPEC §11.3, issue 22): the compiled segment / polyline test against shapely
(GEOS) as the oracle, the zones from a cell mask, GeoJSON and inactive cells, and missions
whose flown polylines never meet a zone."""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely

from possearch.config.scenario import from_dict
from possearch.mission.batch import fly
from possearch.outputs.flightplan import drone_paths
from possearch.world.airspace import (
    cells_geometry,
    mask_edges,
    point_inside,
    polygon_edges,
    segment_hits,
)
from possearch.world.build import world
from tests.conftest import small_dict
from tests.helpers import ROOT


def zones_geometry():
    """Two overlapping boxes and a triangle, merged: a non-convex union with a notch."""
    return shapely.union_all([shapely.box(2, 2, 6, 4), shapely.box(4, 3, 5, 8),
                              shapely.Polygon([(7, 1), (9, 1), (8, 3)])])  # fmt: skip


def test_segment_test_agrees_with_shapely():
    """Random segments, and segments built to touch the zones' vertices and run along
    their edges (the boundary counts): ``segment_hits or an end inside`` equals GEOS's
    ``intersects`` on every one."""
    z = zones_geometry()
    edges = polygon_edges(z)
    rng = np.random.default_rng(1)
    segs = list(rng.uniform(0, 10, (3000, 4)))
    verts = shapely.get_coordinates(z)
    for vx, vy in verts:  # end exactly on a vertex, from outside
        segs.append(np.array([vx, vy, vx + 3.0, vy - 5.0]))
    segs += [np.array([0.0, 2.0, 10.0, 2.0]), np.array([6.0, 0.0, 6.0, 3.0]),
             np.array([5.0, 9.0, 5.0, 8.0]), np.array([0.0, 8.0, 4.0, 8.0])]  # fmt: skip
    for s in segs:
        ax, ay, bx, by = (float(v) for v in s)
        ours = segment_hits(ax, ay, bx, by, edges) or point_inside(ax, ay, edges)
        assert ours == shapely.intersects(z, shapely.LineString([(ax, ay), (bx, by)])), s


def test_point_inside_is_the_union():
    z = zones_geometry()
    edges = polygon_edges(z)
    pts = np.random.default_rng(2).uniform(0, 10, (4000, 2))
    ours = np.array([point_inside(float(x), float(y), edges) for x, y in pts])
    np.testing.assert_array_equal(ours, shapely.contains_xy(z, pts[:, 0], pts[:, 1]))


def test_mask_edges_bound_the_cells():
    """The merged edges of a mask's cells: the same rings as shapely's union of the closed
    cells (same total length), and the same inside test."""
    rng = np.random.default_rng(3)
    m = rng.random((9, 12)) < 0.3
    m[0, :] = True  # touching the grid's edge
    edges = mask_edges(m, 2.0)
    geom = cells_geometry(m, 2.0)
    assert np.hypot(edges[:, 2] - edges[:, 0], edges[:, 3] - edges[:, 1]).sum() == pytest.approx(
        geom.boundary.length)  # fmt: skip
    pts = rng.uniform(0, 24, (3000, 2)) + 1e-7  # off the cell lines
    ours = np.array([point_inside(float(x), float(y), edges) for x, y in pts])
    np.testing.assert_array_equal(ours, shapely.contains_xy(geom, pts[:, 0], pts[:, 1]))


def zoned(tmp_path, **over):
    """The small scenario with a 8 km x 4 km zone in its middle (a .npy cell mask)."""
    d = small_dict()
    m = np.zeros((18, 20), dtype=bool)
    m[7:11, 6:14] = True  # x 6..14 km, y 7..11 km
    np.save(tmp_path / "zone.npy", m)
    d["area"]["no_fly_file"] = str(tmp_path / "zone.npy")
    d["drone"].update(start_jitter_m=1000.0, start_jitter_deg=30.0)  # starts >= 4 km away
    # the slow turns of the paper cannot always avoid a zone met head on: the reachable
    # rule (with the zones) keeps a way out (SPEC §10.7, §11.3)
    d["planner"] = {"admissibility": "reachable"}
    d["search"]["max_steps"] = 30
    for k, v in over.items():
        d.setdefault(k, {}).update(v)
    return from_dict(d), shapely.box(6000, 7000, 14000, 11000)


@pytest.mark.parametrize("method", ["possibilistic", "bayes-true:lookahead-2", "bayes-true:mcts",
                                    "possibilistic:lawnmower"])  # fmt: skip
def test_flown_polylines_avoid_the_zone(tmp_path, method):
    """Jittered missions: no segment of any drone's flyable polyline meets the zone (GEOS)."""
    sc, zone = zoned(tmp_path, planner={"iterations": 60})
    assert world(sc).airspace.edges.shape == (4, 4)  # the box's four sides, runs merged
    close = 0
    for run in range(4):
        res = fly(sc, method, seed=5, run=run)
        for path in drone_paths(res, sc):
            line = shapely.LineString(path.xy)
            assert not line.intersects(zone), (method, run)
            close += line.distance(zone) < 2000.0
    if method != "possibilistic:lawnmower":
        assert close > 0  # the zone was in the way, not far from every path


def test_fleet_and_scan_interval_avoid_the_zone(tmp_path):
    sc, zone = zoned(tmp_path, drone={"count": 2, "scan_interval_s": 20.0})
    for run in range(2):
        res = fly(sc, "bayes-true", seed=1, run=run)
        for path in drone_paths(res, sc):
            assert not shapely.LineString(path.xy).intersects(zone)


def test_without_zones_nothing_changes(small, tmp_path):
    """An empty mask is no airspace: the mission is the 0.2 one bit for bit."""
    d = small_dict()
    np.save(tmp_path / "none.npy", np.zeros((18, 20), dtype=bool))
    d["area"]["no_fly_file"] = str(tmp_path / "none.npy")
    sc = from_dict(d)
    assert world(sc).airspace is None
    a, b = fly(sc, "possibilistic", 0, 0, 15), fly(small, "possibilistic", 0, 0, 15)
    np.testing.assert_array_equal(a.columns["x_m"], b.columns["x_m"])


def test_geojson_zone_equals_its_cell_mask(tmp_path):
    """A GeoJSON zone on a placed rectangle drawn on cell lines admits exactly the actions
    the same zone as a cell mask admits (random poses around it)."""
    sc_mask, zone = zoned(tmp_path)
    frame = world(from_dict({**small_dict(), "area": {**small_dict()["area"],
                                                      "origin_lon": 10.0, "origin_lat": 45.0}})
                  ).placement  # fmt: skip
    lon, lat = frame.to_lonlat(*np.asarray(zone.exterior.coords).T)
    ring = [[float(a), float(b)] for a, b in zip(lon, lat, strict=True)]
    (tmp_path / "zone.geojson").write_text(json.dumps(
        {"type": "Polygon", "coordinates": [ring]}), encoding="utf-8")  # fmt: skip
    d = small_dict()
    d["area"].update(origin_lon=10.0, origin_lat=45.0, no_fly_file=str(tmp_path / "zone.geojson"))
    sc_geo = from_dict(d)
    a, b = world(sc_mask).airspace, world(sc_geo).airspace
    geo_zone = shapely.from_wkb(b.zones_wkb)
    # GeoJSON sides are straight in lon/lat (densified to 0.01 degree): an 8 km side
    # bows by under 2 m against the straight side in UTM metres
    assert shapely.hausdorff_distance(geo_zone, zone) < 2.0
    rng = np.random.default_rng(7)
    same = 0
    for x, y, th in zip(rng.uniform(2000, 18000, 300), rng.uniform(2000, 16000, 300),
                        rng.uniform(-np.pi, np.pi, 300), strict=True):  # fmt: skip
        ca, cb = a.clear(x, y, th), b.clear(x, y, th)
        same += int(np.array_equal(ca, cb))
    assert same >= 290  # a polyline grazing a side within 2 m may differ


def test_lake_stays_over_water(tmp_path):
    """On the lake with planner.stay_over_active, no path point is over land (inactive
    cells), and no leg crosses land either."""
    from possearch.config.load import load_config

    sc = load_config(None, ROOT / "examples/lake/config.toml",
                     ["planner.stay_over_active=true", "planner.admissibility='reachable'",
                      "search.max_steps=60"])  # fmt: skip
    g = world(sc).grid
    land = cells_geometry(~g.active.reshape(g.ny, g.nx), g.cell_m)
    for run in range(2):
        res = fly(sc, "possibilistic", seed=0, run=run)
        (path,) = drone_paths(res, sc)
        assert not shapely.LineString(path.xy).intersects(land)


def test_zone_errors(tmp_path):
    d = small_dict()
    np.save(tmp_path / "bad.npy", np.zeros((3, 3), dtype=bool))
    d["area"]["no_fly_file"] = str(tmp_path / "bad.npy")
    with pytest.raises(Exception, match=r"area.no_fly_file: shape \(3, 3\) does not match"):
        from_dict(d)
    (tmp_path / "z.geojson").write_text('{"type": "Polygon", "coordinates": []}')
    d["area"]["no_fly_file"] = str(tmp_path / "z.geojson")
    with pytest.raises(Exception, match="area.no_fly_file: GeoJSON zones need the area"):
        from_dict(d)


def test_start_inside_a_zone_is_refused(tmp_path):
    d = small_dict()
    m = np.zeros((18, 20), dtype=bool)
    m[0:2, 9:11] = True  # the start (10 km, 0) lies on this zone's south side
    np.save(tmp_path / "z.npy", m)
    d["area"]["no_fly_file"] = str(tmp_path / "z.npy")
    d["drone"]["start_y_m"] = 500.0
    with pytest.raises(Exception, match=r"drone.start_x_m: start inside a no-fly zone"):
        from_dict(d)


def test_plan_exports_the_zones(tmp_path):
    """The zone is an exclusion polygon of the QGroundControl fence and a KML polygon."""
    from possearch.mission.batch import fly_open_loop
    from possearch.outputs.flightplan import flight_plans, qgc_plan

    sc, zone = zoned(tmp_path, area={"origin_lon": 10.0, "origin_lat": 45.0})
    res = fly_open_loop(sc, "possibilistic", steps=5)
    (p,) = flight_plans(res, sc)
    fence = qgc_plan(p)["geoFence"]["polygons"]
    assert [f["inclusion"] for f in fence] == [True, False]
    frame = world(sc).placement
    lat, lon = np.asarray(fence[1]["polygon"]).T
    x, y = frame.to_local(lon, lat)
    got = shapely.Polygon(np.column_stack([x, y]))
    assert shapely.hausdorff_distance(got, zone) < 1e-3


def test_lookahead_sequences_avoid_the_zone(tmp_path):
    """lookahead-2 near the zone: every first action's best score, compiled and NumPy,
    equals a brute force over the sequences whose every polyline (flight.action_points)
    stays out of the zone by GEOS and ends inside S."""
    from possearch.mission.stepper import Mission
    from possearch.planning.base import end_poses
    from possearch.planning.lookahead import LookaheadPlanner
    from possearch.world.flight import action_points

    sc, zone = zoned(tmp_path)
    m = Mission(sc, "bayes-true:lookahead-2", np.zeros((0, 2)),
                np.array([[10_000.0, 5_200.0, np.pi / 2]]))  # fmt: skip
    view = m.view(0)
    acts, v, g = view.actions, view.speed, view.grid
    e = sc.plan.max_chord_error_m
    b = view.belief

    def step(x, y, th, a):
        om, du = float(acts.omega[a]), float(acts.duration[a])
        xy, ths, _, _ = action_points(x, y, th, v, om, du, acts.scan_times(du), e)
        poly = np.vstack([[x, y], xy])
        ok = not shapely.LineString(poly).intersects(zone)
        ok = ok and 0 <= xy[-1, 0] <= g.width_m and 0 <= xy[-1, 1] <= g.height_m
        return ok, float(xy[-1, 0]), float(xy[-1, 1]), float(ths[-1])

    want = np.full(len(acts), -np.inf)
    blocked_inner = 0
    for a0 in range(len(acts)):
        ok0, x1, y1, t1 = step(view.x, view.y, view.theta, a0)
        if not ok0:
            continue
        for a1 in range(len(acts)):
            ok1, x2, y2, _ = step(x1, y1, t1, a1)
            if not ok1:
                blocked_inner += 1
                continue
            scans = [g.disk(x1, y1, b.max_range_m, b.altitude_m),
                     g.disk(x2, y2, b.max_range_m, b.altitude_m)]  # fmt: skip
            want[a0] = max(want[a0], b.reward_of_scans(scans))
    assert blocked_inner > 0  # the zone cut some second actions
    planner = LookaheadPlanner(2)
    ex, ey, eth, admissible = end_poses(view)
    assert np.array_equal(np.isfinite(want), admissible)
    got = planner.compiled_best(view, ex, ey, eth, admissible, prune=False)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
    numpy = dict.fromkeys(range(len(acts)), -np.inf)
    for seq, score in planner.scores(view, ex, ey, eth, admissible, prune=False):
        numpy[seq[0]] = max(numpy[seq[0]], score)
    np.testing.assert_allclose([numpy[a] for a in range(len(acts))], want, rtol=1e-9, atol=1e-12)


def test_lanes_are_cut_around_the_zone_by_hand():
    """A lane along x at y = 9 km through the 6..14 km x 7..11 km box, margin 1 km: pieces
    x in [1, 5] and [15, 19] km (the box grown by 1 km spans 5..15 km there)."""
    from possearch.planning.lawnmower import _piece_pattern, cut_lanes

    zone = shapely.to_wkb(shapely.box(6000, 7000, 14000, 11000))
    lanes = [((1000.0, 9000.0), (19000.0, 9000.0)), ((19000.0, 3000.0), (1000.0, 3000.0))]
    cut = cut_lanes(lanes, zone, 1000.0)
    p0, p1 = cut[0]
    assert p0 == ((1000.0, 9000.0), (5000.0, 9000.0))
    assert p1 == ((15000.0, 9000.0), (19000.0, 9000.0))
    assert cut[1] == [lanes[1]]  # a lane clear of the zone is one piece
    # flown from the west: the first lane's pieces west to east, then the next lane back
    route = _piece_pattern(cut, 0.0, 9000.0)
    assert route[:4] == [(1000.0, 9000.0), (5000.0, 9000.0), (15000.0, 9000.0), (19000.0, 9000.0)]
    assert route[4:] == [(19000.0, 3000.0), (1000.0, 3000.0)]


def test_lawnmower_covers_both_sides_of_the_zone(tmp_path):
    """With the zone across the middle lanes, the lawnmower still flies their pieces on
    both sides (scan poses west and east of the zone within its y band) and never enters."""
    still = {"start_jitter_m": 0.0, "start_jitter_deg": 0.0}
    sc, zone = zoned(tmp_path, search={"max_steps": 400}, drone=still)
    res = fly(sc, "possibilistic:lawnmower", seed=0, run=0)
    (path,) = drone_paths(res, sc)
    assert not shapely.LineString(path.xy).intersects(zone)
    xy = path.xy[path.scan]
    band = (xy[:, 1] > 7000) & (xy[:, 1] < 11000)
    assert np.any(band & (xy[:, 0] < 6000)) and np.any(band & (xy[:, 0] > 14000))


def test_viewer_history_holds_the_zones(tmp_path):
    """A run with a zone writes its rings into history.npz; the viewer's payload has them
    (grid metres), and a damaged zones member is refused in one line."""
    from possearch.outputs import fly_and_write
    from possearch.report.viewer import payload

    sc, zone = zoned(tmp_path, search={"max_steps": 3})
    fly_and_write(sc, "possibilistic", 0, tmp_path / "run", figures=False)
    (ring,) = payload(tmp_path / "run")["zones"]
    assert shapely.equals(shapely.Polygon(ring), zone)
    with np.load(tmp_path / "run" / "history.npz") as h:
        members = {k: h[k] for k in h.files}
    members["zones"] = np.array("[[1, 2, 3]]")
    np.savez_compressed(tmp_path / "run" / "history.npz", **members)
    with pytest.raises(Exception, match="member 'zones' is not a list of rings"):
        payload(tmp_path / "run")


def test_mission_geojson_holds_the_zones(tmp_path):
    from possearch.outputs import fly_and_write

    sc, zone = zoned(tmp_path, area={"origin_lon": 10.0, "origin_lat": 45.0},
                     search={"max_steps": 3})  # fmt: skip
    fly_and_write(sc, "possibilistic", 0, tmp_path / "run", figures=False)
    fc = json.loads((tmp_path / "run" / "mission.geojson").read_text())
    (f,) = [f for f in fc["features"] if f["properties"]["kind"] == "no-fly"]
    frame = world(sc).placement
    ring = np.asarray(f["geometry"]["coordinates"][0])
    x, y = frame.to_local(ring[:, 0], ring[:, 1])
    assert shapely.hausdorff_distance(shapely.Polygon(np.column_stack([x, y])), zone) < 0.05


def test_lawnmower_skips_a_waypoint_it_cannot_reach():
    """With zones, a waypoint not reached within DETOUR_STEPS steps is skipped (a drone
    held away from it, as by a pocket of a zone); without zones it is kept for ever."""
    from possearch.planning.lawnmower import DETOUR_STEPS, LawnmowerPlanner
    from possearch.world.grid import Grid

    g = Grid(20, 18, 1000.0)
    zone = shapely.to_wkb(shapely.box(9000, 8000, 11000, 10000))
    for zones, skips in ((zone, True), (None, False)):
        lm = LawnmowerPlanner(g, 20.0, 2000.0, 4000.0, 0.0, zones)
        first = lm.waypoint(0, 100.0, 100.0)
        seen = [lm.waypoint(0, 100.0, 100.0) for _ in range(DETOUR_STEPS + 2)]
        assert seen[DETOUR_STEPS - 2] == first  # still on it before the limit
        assert (seen[-1] != first) is skips
