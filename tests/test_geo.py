"""Geographic areas, raster priors and GIS exports (issue 15, SPEC §10.9)."""

from __future__ import annotations

import json
import math

import numpy as np
import pyproj  # the [geo] extra: make test installs it (dev)
import pytest
import rasterio
import tomli_w

from possearch import ConfigError, fly, from_dict
from possearch.geo.area import load_area, north_up, utm_epsg
from possearch.world.build import world
from tests.conftest import small_dict
from tests.helpers import cli

UTM32 = 32632
# a 10 km x 8 km square on the central meridian of UTM zone 32 (lon 9 E), a 4 km x 2 km hole
E0, N0 = 495_000.0, 5_200_000.0
SQUARE = [(0, 0), (10_000, 0), (10_000, 8_000), (0, 8_000), (0, 0)]
HOLE = [(3_000, 2_000), (3_000, 4_000), (7_000, 4_000), (7_000, 2_000), (3_000, 2_000)]


def _lonlat(ring, e0=E0, n0=N0):
    t = pyproj.Transformer.from_crs(UTM32, 4326, always_xy=True)
    lon, lat = t.transform([e0 + x for x, _ in ring], [n0 + y for _, y in ring])
    return [[float(a), float(b)] for a, b in zip(lon, lat, strict=True)]


def write_polygon(path, rings=(SQUARE, HOLE), kind="Polygon"):
    geometry = {"type": kind, "coordinates": [_lonlat(r) for r in rings]}
    path.write_text(json.dumps({"type": "Feature", "properties": {}, "geometry": geometry}))
    return path


def geo_dict(tmp_path, **over) -> dict:
    d = small_dict()
    d["area"] = {"polygon_file": str(write_polygon(tmp_path / "area.geojson")),
                 "cell_size_m": 1000.0}  # fmt: skip
    d["targets"] = {"count": 6, "placement": "uniform"}
    lon, lat = _lonlat([(1_500, 6_500)])[0]
    d["drone"].pop("start_x_m")
    d["drone"].pop("start_y_m")
    d["drone"].update(start_lon=lon, start_lat=lat, start_heading_deg=0.0)
    d["search"]["max_steps"] = 12
    for section, values in over.items():
        d.setdefault(section, {}).update(values)
    return d


def test_utm_coordinates_of_known_points():
    """On a central meridian the easting is 500 000 m; at 45 N the northing is the meridian
    arc 4 984 944.38 m (WGS84) times k0 = 0.9996, i.e. 4 982 950.40 m."""
    assert utm_epsg(9.0, 47.0) == 32632 and utm_epsg(-70.6, -33.4) == 32719
    assert utm_epsg(180.0, 10.0) == 32660
    t = pyproj.Transformer.from_crs(4326, 32631, always_xy=True)
    e, n = t.transform(3.0, 45.0)
    assert e == pytest.approx(500_000.0, abs=1e-6)
    assert n == pytest.approx(4_984_944.378 * 0.9996, abs=0.01)


def test_polygon_with_a_hole_gives_the_hand_computed_mask(tmp_path):
    frame = load_area(str(write_polygon(tmp_path / "a.geojson")), 1000.0, None, 10**6)
    assert frame.epsg == UTM32
    # GeoJSON edges are straight in lon/lat: the southern edge is a parallel, which bows
    # 2.1 m south in UTM, so the box is 8 002 m high and gets a ninth row (all outside)
    assert (frame.nx, frame.ny) == (10, 9)
    assert frame.x0 == pytest.approx(E0, abs=0.01) and frame.y0 == pytest.approx(N0 - 2.1, abs=0.1)
    want = np.ones((9, 10), dtype=bool)
    want[8, :] = False
    want[2:4, 3:7] = False  # centres (3.5..6.5 km, 2.5..3.5 km) lie in the hole
    np.testing.assert_array_equal(frame.mask, want)
    # grid metres and longitude / latitude round trip, and a known corner
    lon, lat = frame.to_lonlat(np.array([0.0, 1234.5]), np.array([0.0, 6789.0]))
    x, y = frame.to_local(lon, lat)
    np.testing.assert_allclose(x, [0.0, 1234.5], atol=1e-6)
    np.testing.assert_allclose(y, [0.0, 6789.0], atol=1e-6)
    corner = _lonlat([(0, 0)])[0]
    cx, cy = frame.to_local(*corner)
    assert abs(float(cx) - (E0 - frame.x0)) < 1e-6 and abs(float(cy) - (N0 - frame.y0)) < 1e-6


def test_a_geographic_scenario_flies_inside_its_polygon(tmp_path):
    sc = from_dict(geo_dict(tmp_path))
    g = world(sc).grid
    assert (g.nx, g.ny, g.n_active) == (10, 9, 72)
    x, y = world(sc).start_xy
    geo = world(sc).geo
    assert x == pytest.approx(E0 + 1_500.0 - geo.x0, abs=1e-6)
    assert y == pytest.approx(N0 + 6_500.0 - geo.y0, abs=1e-6)
    res = fly(sc, "bayes-true", 0, 0, 5)
    cells = (res.targets[:, 1] // 1000).astype(int) * g.nx + (res.targets[:, 0] // 1000).astype(int)
    assert g.active[cells].all()  # targets only in active cells (not in the hole)
    assert sc.to_dict()["area"]["polygon_file"].endswith("area.geojson")
    assert world(from_dict(sc.to_dict())).grid.n_active == 72  # the config round trip


@pytest.mark.parametrize(
    "change, key, match",
    [
        ("json", "area.polygon_file", "not readable GeoJSON"),
        ("line", "area.polygon_file", "not a GeoJSON Polygon or MultiPolygon"),
        ("bowtie", "area.polygon_file", "invalid polygon .Self-intersection"),
        ("empty", "area.polygon_file", "empty polygon|holds no polygon|malformed"),
        ("latlon", "area.polygon_file", "not a WGS84 longitude, latitude"),
        ("huge", "area.polygon_file", "too large for one UTM zone"),
        ("cell", "area.cell_size_m", "no cell centre lies inside the polygon"),
        ("outside", "drone.start_lon", "start outside the area polygon"),
        ("width", "area.width_m", "given with area.polygon_file"),
        ("epsg", "area.epsg", "not a projected CRS in metres"),
        ("missing", "area.polygon_file", "file not found"),
        ("unknown-epsg", "area.epsg", "unknown EPSG code"),
        ("rectangle-start", "drone.start_lon", "needs a geographic area"),
        ("rectangle-raster", "prior.raster", "needs a geographic area"),
    ],
)
def test_bad_areas_are_refused_in_one_line(tmp_path, change, key, match):
    d = geo_dict(tmp_path)
    path = tmp_path / "bad.geojson"
    if change == "json":
        path.write_text("{not json")
    elif change == "line":
        path.write_text(json.dumps({"type": "LineString", "coordinates": [[9, 47], [9.1, 47]]}))
    elif change == "bowtie":
        ring = [[9.0, 47.0], [9.1, 47.1], [9.1, 47.0], [9.0, 47.1], [9.0, 47.0]]
        path.write_text(json.dumps({"type": "Polygon", "coordinates": [ring]}))
    elif change == "empty":
        path.write_text(json.dumps({"type": "Polygon", "coordinates": []}))
    elif change == "latlon":
        ring = [[47.0, 9.0], [47.0, 99.0], [47.1, 99.0], [47.0, 9.0]]
        path.write_text(json.dumps({"type": "Polygon", "coordinates": [ring]}))
    elif change == "huge":
        ring = [[0.0, 10.0], [20.0, 10.0], [20.0, 11.0], [0.0, 11.0], [0.0, 10.0]]
        path.write_text(json.dumps({"type": "Polygon", "coordinates": [ring]}))
    if change in ("json", "line", "bowtie", "empty", "latlon", "huge"):
        d["area"]["polygon_file"] = str(path)
    elif change == "missing":
        d["area"]["polygon_file"] = str(tmp_path / "nowhere.geojson")
    elif change == "cell":
        d["area"]["cell_size_m"] = 50_000.0
    elif change == "outside":
        d["drone"]["start_lon"], d["drone"]["start_lat"] = _lonlat([(5_000, 3_000)])[0]  # hole
    elif change == "width":
        d["area"]["width_m"] = 10_000.0
    elif change == "epsg":
        d["area"]["epsg"] = 4326
    elif change == "unknown-epsg":
        d["area"]["epsg"] = 999_999
    elif change.startswith("rectangle"):
        d["area"] = {"width_m": 10_000.0, "height_m": 8_000.0, "cell_size_m": 1000.0}
        if change == "rectangle-raster":
            d["drone"] = {**small_dict()["drone"], "start_x_m": 5_000.0, "start_y_m": 100.0}
            d["prior"] = {"raster": str(tmp_path / "any.tif")}
    with pytest.raises(ConfigError, match=match) as err:
        from_dict(d)
    text = str(err.value)
    assert text.startswith(key) and "\n" not in text


def test_a_geographic_config_without_the_extra_names_it(tmp_path, monkeypatch):
    import importlib

    real = importlib.import_module

    def no_geo(name, *a, **kw):
        if name.split(".")[0] in ("pyproj", "shapely", "rasterio"):
            raise ImportError(name)
        return real(name, *a, **kw)

    monkeypatch.setattr(importlib, "import_module", no_geo)
    with pytest.raises(ConfigError, match=r"possearch\[geo\]") as err:
        from_dict(geo_dict(tmp_path))
    assert str(err.value).startswith("area.polygon_file")


def _write_raster(path, values, transform, crs=UTM32, nodata=None):
    with rasterio.open(path, "w", driver="GTiff", height=values.shape[0], width=values.shape[1],
                       count=1, dtype="float32", crs=f"EPSG:{crs}", transform=transform,
                       nodata=nodata) as dst:  # fmt: skip
        dst.write(values.astype(np.float32), 1)
    return path


def test_a_raster_prior_is_averaged_over_each_cell_by_hand(tmp_path):
    """500 m pixels aligned with the 1 km cells: each cell is the mean of its valid pixels
    (four, or fewer where nodata); a cell with none is inactive."""
    frame = load_area(str(write_polygon(tmp_path / "a.geojson")), 1000.0, None, 10**6)
    rng = np.random.default_rng(0)
    px = rng.uniform(0.0, 0.5, size=(18, 20))  # north row first, 9 x 10 cells of 2 x 2 pixels
    px[2, 0] = -9999.0  # one nodata pixel in the north-west active cell (row 7)
    px[16:18, 18:20] = -9999.0  # the whole south-east cell
    t = north_up(frame.x0, frame.y0 + 9000.0, 500.0)
    lo = _write_raster(tmp_path / "lo.tif", px, t, nodata=-9999.0)
    hi = _write_raster(tmp_path / "hi.tif", np.where(px < 0, px, px + 0.3), t, nodata=-9999.0)
    sc = from_dict(geo_dict(tmp_path, prior={"raster": str(lo), "raster_hi": str(hi)}))
    g = world(sc).grid
    p_lo, p_hi = world(sc).prior_interval
    for j in range(9):  # j: grid row from the south
        for i in range(10):
            block = px[2 * (8 - j) : 2 * (8 - j) + 2, 2 * i : 2 * i + 2]
            valid = block[block > -1]
            cell = j * 10 + i
            if valid.size == 0 or not frame.mask[j, i]:
                assert not g.active[cell]
                continue
            assert g.active[cell]
            assert p_lo[cell] == pytest.approx(valid.mean(), abs=1e-6)
            assert p_hi[cell] == pytest.approx(valid.mean() + 0.3, abs=1e-6)
    assert not g.active[0 * 10 + 9]  # the south-east cell had no data
    assert g.n_active == 72 - 1


def test_a_raster_prior_outside_zero_one_is_refused(tmp_path):
    frame = load_area(str(write_polygon(tmp_path / "a.geojson")), 1000.0, None, 10**6)
    t = north_up(frame.x0, frame.y0 + 9000.0, 1000.0)
    bad = _write_raster(tmp_path / "bad.tif", np.full((9, 10), 1.5), t)
    with pytest.raises(ConfigError, match=r"^prior.raster: .*outside \[0, 1\]"):
        from_dict(geo_dict(tmp_path, prior={"raster": str(bad)}))
    with pytest.raises(ConfigError, match=r"^prior.raster: .*file not found"):
        from_dict(geo_dict(tmp_path, prior={"raster": str(tmp_path / "none.tif")}))
    assert math.isfinite(frame.x0)


def test_run_exports_geotiff_geojson_and_lon_lat(tmp_path):
    """``possearch run`` on a polygon: maps.tif read back (CRS, transform, values equal to the
    final maps of the same mission flown in-process, NaN outside), mission.geojson (WGS84
    ranges, one trajectory per drone, one point per estimate and per target), and lon/lat
    columns in steps.csv that are the metres converted."""
    d = geo_dict(tmp_path)
    d["drone"]["count"] = 2
    cfg = tmp_path / "geo.toml"
    cfg.write_text(tomli_w.dumps(d))
    out = tmp_path / "run"
    r = cli("run", "--config", str(cfg), "--method", "possibilistic", "--steps", "8", "--out",
            str(out), "--no-figures", "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    sc = from_dict(d)
    res = fly(sc, "possibilistic", 0, 0, 8)
    g, frame = world(sc).grid, world(sc).geo
    with rasterio.open(out / "maps.tif") as src:
        assert src.crs.to_epsg() == UTM32
        assert tuple(src.transform)[:6] == tuple(frame.transform())[:6]
        assert src.descriptions == ("necessity", "possibility")
        bands = src.read().astype(np.float64)
    want = {"necessity": 1.0 - res.belief.maps()["Pi0"], "possibility": res.belief.maps()["Pi1"]}
    for band, values in zip(bands, want.values(), strict=True):
        grid = band[::-1].reshape(-1)  # north-up file, row 0 southern in the grid
        np.testing.assert_array_equal(np.isnan(grid), ~g.active)
        np.testing.assert_allclose(grid[g.active], values[g.active], rtol=1e-6, atol=1e-7)
    fc = json.loads((out / "mission.geojson").read_text())
    kinds = [f["properties"]["kind"] for f in fc["features"]]
    assert kinds.count("area") == 1 and kinds.count("trajectory") == 2
    assert kinds.count("estimate") == int(res.belief.estimate_mask.sum())
    assert kinds.count("target") == 6
    lon0, lat0 = _lonlat([(0, 0)])[0]
    for f in fc["features"]:
        coords = np.array(f["geometry"]["coordinates"], dtype=object)
        flat = np.array([c for c in _flatten(f["geometry"]["coordinates"])]).reshape(-1, 2)
        assert coords.size and np.all(np.abs(flat[:, 0] - lon0) < 0.3)
        assert np.all(np.abs(flat[:, 1] - lat0) < 0.2)
    traj = [f for f in fc["features"] if f["properties"]["kind"] == "trajectory"]
    assert len(traj[0]["geometry"]["coordinates"]) == 9  # the start and 8 steps
    steps = np.genfromtxt(out / "steps.csv", delimiter=",", names=True)
    lon, lat = frame.to_lonlat(steps["x_m"], steps["y_m"])
    np.testing.assert_allclose(steps["lon"], lon, atol=1e-9)
    np.testing.assert_allclose(steps["lat"], lat, atol=1e-9)
    r = cli("view", str(out))
    assert r.returncode == 0, r.stderr
    page = (out / "mission.html").read_text()
    assert '"epsg":32632' in page and '"rings":[[[' in page


def _flatten(c):
    if isinstance(c[0], int | float):
        yield c[0]
        yield c[1]
        return
    for x in c:
        yield from _flatten(x)


def test_an_experiment_on_a_polygon_exports_the_mean_final_maps(tmp_path):
    """maps_<method>.tif holds each layer's mean over the runs' final maps: checked against
    the missions flown again in-process; the report recreates it."""
    from possearch.experiment.runner import run_experiment

    d = geo_dict(tmp_path)
    sc = from_dict(d)
    out = tmp_path / "exp"
    from possearch.report.tables import write_outputs

    run_experiment(sc, out, ["bayes-true", "possibilistic"], runs=3, steps=6, seed=2, workers=1)
    assert "maps_possibilistic.tif" in write_outputs(out, figures=False)
    g = world(sc).grid
    for m, key in (("bayes-true", "P"), ("possibilistic", "possibility")):
        finals = [fly(sc, m, 2, r, 6, stop_epsilon=0.0).belief.maps() for r in range(3)]
        if key == "P":
            want = np.mean([f["P"] for f in finals], axis=0)
        else:
            want = np.mean([f["Pi1"] for f in finals], axis=0)
        with rasterio.open(out / f"maps_{m}.tif") as src:
            band = src.read(src.descriptions.index(key) + 1).astype(np.float64)[::-1].reshape(-1)
            assert src.crs.to_epsg() == UTM32
        np.testing.assert_allclose(band[g.active], want[g.active], rtol=1e-6, atol=1e-7)
        assert np.isnan(band[~g.active]).all()
    steps = np.genfromtxt(out / "steps.csv", delimiter=",", names=True, dtype=None,
                          encoding="utf-8")  # fmt: skip
    lon, lat = world(sc).geo.to_lonlat(steps["x_m"], steps["y_m"])
    np.testing.assert_allclose(steps["lon"], lon, atol=1e-9)
    np.testing.assert_allclose(steps["lat"], lat, atol=1e-9)
    first = (out / "maps_bayes-true.tif").read_bytes()
    (out / "maps_bayes-true.tif").unlink()
    r = cli("report", str(out), "--no-figures")
    assert r.returncode == 0, r.stderr
    assert (out / "maps_bayes-true.tif").read_bytes() == first


def test_the_lake_example_loads_and_is_made_by_its_script(tmp_path):
    """examples/lake: the script makes the committed files byte for byte; the config gives
    a polygon with an island left out, a prior interval reprojected from EPSG:4326 rasters,
    and a start on the west shore."""
    import shutil
    import subprocess
    import sys

    from tests.helpers import ROOT

    src = ROOT / "examples" / "lake"
    copy = tmp_path / "lake"
    shutil.copytree(src, copy)
    for name in ("area.geojson", "prior_lo.tif", "prior_hi.tif"):
        (copy / name).unlink()
    subprocess.run([sys.executable, str(copy / "make_example.py")], check=True,
                   capture_output=True)  # fmt: skip
    for name in ("area.geojson", "prior_lo.tif", "prior_hi.tif"):
        assert (copy / name).read_bytes() == (src / name).read_bytes(), name
    from possearch import load_config

    sc = load_config(path=src / "config.toml")
    g = world(sc).grid
    assert world(sc).geo.epsg == 32632 and g.cell_m == 500.0
    assert 2500 < g.n_active < g.n_cells
    lo, hi = world(sc).prior_interval
    a = g.active
    assert np.all((0.0 <= lo[a]) & (lo[a] <= hi[a]) & (hi[a] <= 1.0)) and hi[a].max() > 0.2
    x, y = world(sc).start_xy
    assert g.active[int(y // 500) * g.nx + int(x // 500)]
    hole = world(sc).geo.polygon.interiors if hasattr(world(sc).geo.polygon, "interiors") else []
    assert len(list(hole)) == 1
