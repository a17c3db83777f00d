"""Searches already flown (SPEC §11.3, issue 22): the scans along earlier tracks, their
negative information, the same update as the scans flown in a mission, and a plan made
after them."""

from __future__ import annotations

import json

import numpy as np
import pytest

from possearch.config.scenario import from_dict
from possearch.geo.searched import scan_positions
from possearch.mission.batch import fly_open_loop
from possearch.mission.stepper import Mission
from possearch.world.build import world
from tests.conftest import small_dict


def test_scan_positions_by_hand():
    # a 1 000 m leg east then 500 m north, every 400 m: arc lengths 0, 400, 800, 1 200
    xy = np.array([[0.0, 0.0], [1000.0, 0.0], [1000.0, 500.0]])
    np.testing.assert_allclose(scan_positions(xy, 400.0),
                               [[0, 0], [400, 0], [800, 0], [1000, 200]])  # fmt: skip


def placed(tmp_path, geo: dict | None = None, **prior):
    d = small_dict()
    d["area"].update(origin_lon=10.0, origin_lat=45.0)
    if geo is not None:
        (tmp_path / "searched.geojson").write_text(json.dumps(geo), encoding="utf-8")
        d["prior"] = {"searched_file": str(tmp_path / "searched.geojson"), **prior}
    return from_dict(d)


def lonlat(sc, xy):
    lon, lat = world(sc).placement.to_lonlat(xy[:, 0], xy[:, 1])
    return [[float(a), float(b)] for a, b in zip(lon, lat, strict=True)]


def test_earlier_scans_update_as_the_mission_would(tmp_path):
    """The scan poses of 8 report-free steps given as an earlier search (MultiPoint): the
    belief before the new mission equals the one after those 8 steps (to the rounding of
    the lon/lat round trip), for the possibilistic maps and for Bayes."""
    base = placed(tmp_path)
    for method in ("possibilistic", "bayes-true"):
        flown = fly_open_loop(base, method, steps=8)
        poses = flown.paths[0][1:]
        sc = placed(tmp_path, {"type": "MultiPoint", "coordinates": lonlat(base, poses)})
        np.testing.assert_allclose(world(sc).searched_scans[:, :2], poses, atol=1e-6)
        m = Mission(sc, method, np.zeros((0, 2)))
        assert m.searched == 8
        for name, layer in flown.belief.maps().items():
            np.testing.assert_allclose(m.belief.maps()[name], layer, rtol=0, atol=1e-9)
        assert m.belief.information == pytest.approx(flown.belief.information, abs=1e-9)


def test_gpx_and_geojson_tracks_agree(tmp_path):
    base = placed(tmp_path)
    xy = np.array([[2000.0, 3000.0], [15000.0, 3000.0], [15000.0, 12000.0]])
    ring = lonlat(base, xy)
    line = placed(tmp_path, {"type": "Feature", "properties": {"spacing_m": 1500.0},
                             "geometry": {"type": "LineString", "coordinates": ring}})  # fmt: skip
    pts = "".join(f'<trkpt lat="{b:.10f}" lon="{a:.10f}"/>' for a, b in ring)
    (tmp_path / "t.gpx").write_text(
        '<?xml version="1.0"?><gpx version="1.1" creator="t" '
        f'xmlns="http://www.topografix.com/GPX/1/1"><trk><trkseg>{pts}</trkseg></trk></gpx>',
        encoding="utf-8",
    )
    d = small_dict()
    d["area"].update(origin_lon=10.0, origin_lat=45.0)
    d["prior"] = {"searched_file": str(tmp_path / "t.gpx"), "searched_spacing_s": 75.0}
    gpx = from_dict(d)  # 75 s at the small drone's 20 m/s: 1 500 m
    a, b = world(line).searched_scans, world(gpx).searched_scans
    assert a.shape == (15, 4)  # 22 km of track: floor(22 000 / 1 500) + 1 scans
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_a_plan_after_a_search_goes_elsewhere(tmp_path):
    """The plan a method flies from the same start once its first 10 scans are an earlier
    search: it does not fly them again (its scans keep away from the searched ones)."""
    base = placed(tmp_path)
    first = fly_open_loop(base, "possibilistic", steps=10).paths[0][1:]
    sc = placed(tmp_path, {"type": "MultiPoint", "coordinates": lonlat(base, first)})
    again = fly_open_loop(sc, "possibilistic", steps=10).paths[0][1:]
    near = np.hypot(again[:, None, 0] - first[None, :, 0], again[:, None, 1] - first[None, :, 1])
    # the first plan's scans are 1.2-2.4 km apart; the new plan's stay over 1 km from them
    # on average (a few may cross the searched strip on the way to fresh ground)
    assert near.min(axis=1).mean() > 1000.0
    assert not np.allclose(again[:3], first[:3])


def test_searched_errors(tmp_path):
    line = {"type": "LineString", "coordinates": [[10.01, 45.01], [10.05, 45.01]]}
    with pytest.raises(Exception, match="prior.searched_spacing_m: missing"):
        placed(tmp_path, line)
    (tmp_path / "bomb.gpx").write_text('<?xml version="1.0"?><!DOCTYPE gpx [<!ENTITY a "b">]>'
                                       "<gpx/>", encoding="utf-8")  # fmt: skip
    d = small_dict()
    d["area"].update(origin_lon=10.0, origin_lat=45.0)
    d["prior"] = {"searched_file": str(tmp_path / "bomb.gpx"), "searched_spacing_m": 100.0}
    with pytest.raises(Exception, match="prior.searched_file: a GPX file with a DOCTYPE"):
        from_dict(d)
    d = small_dict()
    d["prior"] = {"searched_file": str(tmp_path / "bomb.gpx")}
    with pytest.raises(Exception, match="prior.searched_file: earlier searches need the area"):
        from_dict(d)
    with pytest.raises(Exception, match="prior.searched_file: not a track"):
        placed(tmp_path, {"type": "Polygon", "coordinates": []})


@pytest.mark.parametrize("method", ["possibilistic", "bayes-true"])
def test_an_earlier_sensor_scaled_in_range(tmp_path, method):
    """An earlier scan with range_factor 2 updates the belief exactly as a report-free scan
    of a sensor whose every curve (eq. 18: mu and sigma) and range are twice this one's
    (oracle: that sensor's own belief, the same point)."""
    from possearch.methods import make_belief, parse_method

    base = placed(tmp_path)
    point = np.array([[9_000.0, 8_000.0]])
    where = {"type": "Point", "coordinates": lonlat(base, point)[0]}
    sc = placed(tmp_path, {"type": "Feature", "properties": {"range_factor": 2.0},
                           "geometry": where})  # fmt: skip
    m = Mission(sc, method, np.zeros((0, 2)))
    d = small_dict()
    for c in ("pd_true", "pd_a", "pd_b"):
        d["sensor"][c] = {**d["sensor"][c], "mu_m": 2 * d["sensor"][c]["mu_m"],
                          "sigma_m": 2 * d["sensor"][c]["sigma_m"]}  # fmt: skip
    d["sensor"]["max_range_m"] = 2 * d["sensor"]["max_range_m"]
    wide = from_dict(d)
    b = make_belief(wide, parse_method(method))
    x, y = world(sc).searched_scans[0, :2]
    cells, ranges = world(wide).grid.disk(x, y, wide.sensor.max_range_m, 0.0)
    b.update_reports(cells, ranges, np.zeros(0, dtype=np.int64))
    for name, layer in b.maps().items():
        np.testing.assert_allclose(m.belief.maps()[name], layer, rtol=0, atol=1e-12)
    assert cells.size > world(base).grid.disk(x, y, base.sensor.max_range_m, 0.0)[0].size
