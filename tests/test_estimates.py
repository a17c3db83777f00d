"""Estimates as data (issue 24): ``estimates.csv`` of a run and the store's ``estimates``
table hold the final estimate set (SPEC §6). Checked against the bit-packed estimate mask of
``history.npz``, the grid's cell centres, and an OSPA recomputed here from the file with
SciPy's assignment (an implementation independent of possearch's incremental one), which
must equal ``steps.csv``'s last ``ospa_m``."""

from __future__ import annotations

import csv
import sqlite3

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from possearch import fly, from_dict
from possearch.cli import main
from possearch.experiment.store import Store
from possearch.outputs import fly_and_write
from possearch.world.build import world
from tests.conftest import small_dict
from tests.helpers import write_small


def read_csv(path):
    with open(path, encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    return rows


def ospa_naive(x: np.ndarray, y: np.ndarray, c: float, p: float) -> float:
    """SPEC §6's OSPA by an optimal assignment of the smaller set into the larger."""
    if len(x) == 0 and len(y) == 0:
        return 0.0
    if len(x) == 0 or len(y) == 0:
        return c
    if len(x) > len(y):
        x, y = y, x
    d = np.minimum(c, np.hypot(x[:, None, 0] - y[None, :, 0], x[:, None, 1] - y[None, :, 1]))
    r, s = linear_sum_assignment(d**p)
    total = float(np.sum(d[r, s] ** p)) + c**p * (len(y) - len(x))
    return (total / len(y)) ** (1.0 / p)


@pytest.mark.parametrize("method", ["possibilistic", "bayes-true", "possibilistic-shared"])
def test_estimates_csv_is_the_final_estimate_set(tmp_path, method):
    sc = from_dict(small_dict())
    res, written, _ = fly_and_write(sc, method, seed=4, out=tmp_path, figures=False)
    assert "estimates.csv" in written
    rows = read_csv(tmp_path / "estimates.csv")
    g = world(sc).grid
    cells = np.array([int(r["cell"]) for r in rows], dtype=np.int64)
    assert len(cells) == int(res.columns["n_estimates"][-1]) > 0
    # the same set as the last step of history.npz's bit-packed masks
    data = np.load(tmp_path / "history.npz")
    last = np.unpackbits(data["estimates"][-1])[: g.n_cells].astype(bool)
    assert cells.tolist() == np.flatnonzero(last).tolist()
    xy = np.array([[float(r["x_m"]), float(r["y_m"])] for r in rows])
    assert np.array_equal(xy, g.centres[cells])
    # each layer's value, and the presence above tau
    for name, layer in res.belief.maps().items():
        assert np.array_equal(np.array([float(r[name]) for r in rows]), layer[cells]), name
    presence = np.array([float(r["presence"]) for r in rows])
    assert np.all(presence > res.belief.tau)
    # the OSPA of the file's estimates against targets.csv is steps.csv's last one
    targets = np.array(
        [[float(r["x_m"]), float(r["y_m"])] for r in read_csv(tmp_path / "targets.csv")]
    )
    last_ospa = float(read_csv(tmp_path / "steps.csv")[-1]["ospa_m"])
    want = ospa_naive(xy, targets, sc.ospa.cutoff_m, sc.ospa.order)
    assert last_ospa == pytest.approx(want, rel=1e-9, abs=1e-6)


def test_estimates_csv_on_a_geographic_area_has_lon_lat(tmp_path):
    pytest.importorskip("pyproj")
    from tests.test_geo import geo_dict

    sc = from_dict(geo_dict(tmp_path))
    res, _, _ = fly_and_write(sc, "possibilistic", seed=1, out=tmp_path / "run", figures=False)
    rows = read_csv(tmp_path / "run" / "estimates.csv")
    assert rows and {"lon", "lat"} <= set(rows[0])
    geo = world(sc).geo
    x = np.array([float(r["x_m"]) for r in rows])
    y = np.array([float(r["y_m"]) for r in rows])
    lon, lat = geo.to_lonlat(x, y)
    assert np.allclose([float(r["lon"]) for r in rows], lon, rtol=0, atol=1e-12)
    assert np.allclose([float(r["lat"]) for r in rows], lat, rtol=0, atol=1e-12)


def test_an_experiment_keeps_each_runs_estimates_in_the_store(tmp_path):
    cfg = write_small(tmp_path / "small.toml", search={"max_steps": 12})
    d = small_dict()
    d["search"]["max_steps"] = 12
    out = tmp_path / "exp"
    code = main(["experiment", "--config", str(cfg), "--methods", "possibilistic,bayes-mid",
                 "--runs", "2", "--workers", "1", "--out", str(out), "--quiet",
                 "--no-figures"])  # fmt: skip
    assert code == 0
    sc = from_dict(d)
    store = Store.open_readonly(out / "runs.sqlite")
    try:
        for method in ("possibilistic", "bayes-mid"):
            for run in (0, 1):
                res = fly(sc, method, seed=0, run=run)
                cells = np.flatnonzero(res.belief.estimate_mask & res.grid.active)
                got = store.estimates(method, run)
                assert [c for c, *_ in got] == cells.tolist()
                assert np.array_equal(np.array([[x, y] for _, x, y, _ in got]).reshape(-1, 2),
                                      res.grid.centres[cells])  # fmt: skip
                assert [v for *_, v in got] == res.belief.presence_map()[cells].tolist()
    finally:
        store.close()
    # plain SQL, as a user reads it
    with sqlite3.connect(out / "runs.sqlite") as conn:
        n = conn.execute("SELECT count(*) FROM estimates WHERE method = 'bayes-mid'").fetchone()
    assert n[0] == sum(len(Store.open_readonly(out / "runs.sqlite").estimates("bayes-mid", r))
                       for r in (0, 1))  # fmt: skip
