"""Hardening 0.2's surfaces (issue 25): every hostile input is built here and must give one
line naming the key or option, quickly, with no traceback.

Classes: unbounded reads (devices, huge files), deep nesting, lenient GeoJSON and rasters,
``--set`` that swallows text.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from possearch import ConfigError, from_dict
from possearch.config.overrides import parse_value
from possearch.files import MAX_NESTING, InputFileError, nesting, read_input
from tests.conftest import small_dict
from tests.helpers import cli, write_small

ZERO = "/dev/zero"


def one_line(r, *needles: str) -> str:
    """The command failed with exit 2 and one line on stderr holding every needle."""
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


# -- 1. unbounded reads ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("section", "key"),
    [("area", "polygon_file"), ("area", "mask_file"), ("prior", "file"), ("prior", "raster")],
)
def test_a_device_named_as_an_input_file_is_refused_unread(tmp_path, section, key):
    from tests.test_geo import geo_dict

    d = geo_dict(tmp_path) if key != "mask_file" else small_dict()
    d.setdefault(section, {})[key] = ZERO
    # "not a regular file" is said before any byte is read (0.2 read until memory ran out)
    with pytest.raises(ConfigError, match=rf"^{section}.{key}: not a regular file") as err:
        from_dict(d)
    assert "\n" not in str(err.value)


def test_a_device_as_config_grid_or_grid_config_is_one_line(tmp_path):
    one_line(cli("run", "--config", ZERO, "--out", str(tmp_path / "a")), "--config",
             "not a regular file")  # fmt: skip
    one_line(cli("sweep", "--grid", ZERO, "--out", str(tmp_path / "b")), "--grid",
             "not a regular file")  # fmt: skip
    grid = tmp_path / "grid.toml"
    grid.write_text(f'config = "{ZERO}"\nruns = 1\n[axes]\n"search.tau" = [0.7, 0.8]\n')
    one_line(cli("sweep", "--grid", str(grid), "--out", str(tmp_path / "c")),
             "not a regular file")  # fmt: skip


def test_a_huge_input_file_is_refused_by_its_size_before_reading(tmp_path):
    big = tmp_path / "huge.npy"
    with open(big, "wb") as fh:  # sparse: 3 GiB on paper, nothing on disk
        fh.truncate(3 * 2**30)
    d = small_dict()
    d["area"]["mask_file"] = str(big)
    with pytest.raises(ConfigError, match=r"^area.mask_file: 3221225472 bytes, over the 1024 MiB"):
        from_dict(d)
    cfg = tmp_path / "big.toml"
    with open(cfg, "wb") as fh:
        fh.truncate(5 * 2**20)
    with pytest.raises(InputFileError, match="over the 4 MiB limit"):
        from possearch.config.load import load_config

        try:
            load_config(path=cfg)
        except ConfigError as exc:
            raise InputFileError(exc.what) from None
    with pytest.raises(InputFileError, match="is a directory"):
        read_input(tmp_path, 10)


# -- 2. deep nesting -------------------------------------------------------------------------
def test_nesting_is_measured_outside_strings_and_comments():
    assert nesting('a = [[1, 2], {b = "[[[["}] # [[[[') == 2
    assert nesting("x = '''\n[[[\n'''\ny = [\"\\\"[\"]") == 1
    assert nesting("[" * 100_000) == 100_000


def test_deep_geojson_and_toml_are_refused_before_parsing(tmp_path):
    deep = tmp_path / "deep.geojson"
    deep.write_text('{"type": "Polygon", "coordinates": ' + "[" * 100_000 + "]" * 100_000 + "}")
    d = small_dict()
    d["area"] = {"polygon_file": str(deep), "cell_size_m": 1000.0}
    with pytest.raises(ConfigError, match=rf"area.polygon_file: nested deeper than {MAX_NESTING}"):
        from_dict(d)
    cfg = tmp_path / "deep.toml"
    cfg.write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    one_line(cli("run", "--config", str(cfg), "--out", str(tmp_path / "o")), "nested deeper")


# -- 8. --set is one value -------------------------------------------------------------------
def test_a_set_value_is_exactly_one_toml_value(tmp_path):
    assert parse_value("0.5") == 0.5 and parse_value("line") == "line"
    assert parse_value("[1,\n 2]") == [1, 2]  # one value over two lines is one value
    for text in ("0.5\nzeta=0.1", "0.5\n[search]\ntau = 0.9", "a\nb", "0.5 x = 1"):
        with pytest.raises(ConfigError, match=r"^--set: (more than one|not one) TOML value"):
            parse_value(text)
    cfg = write_small(tmp_path / "s.toml")
    one_line(cli("run", "--config", str(cfg), "--set", "search.tau=0.5\nzeta=0.1", "--out",
                 str(tmp_path / "o")), "--set", "more than one TOML value")  # fmt: skip


def test_a_sweep_axis_of_too_many_values_is_refused_at_once(tmp_path):
    values = ",".join(f"{0.5 + i * 1e-6:.6f}" for i in range(10_001))
    one_line(cli("sweep", "--preset", "paper", "--set", f"search.tau={values}", "--out",
                 str(tmp_path / "o")), "10001 values on one axis")  # fmt: skip
    assert not (tmp_path / "o").exists()  # refused before any work


# -- 9. RFC 7946 and rasters -----------------------------------------------------------------
def _geo(tmp_path, rings, kind="Polygon"):
    from tests.test_geo import geo_dict, write_polygon

    d = geo_dict(tmp_path)
    path = write_polygon(tmp_path / "area.geojson")
    data = json.loads(path.read_text())
    data["geometry"] = {"type": kind, "coordinates": rings}
    path.write_text(json.dumps(data))
    return d


def _ring():
    from tests.test_geo import SQUARE, _lonlat

    return _lonlat(SQUARE)


def test_geojson_rings_must_be_closed_and_positions_numbers(tmp_path):
    pytest.importorskip("shapely")
    ring = _ring()
    with pytest.raises(ConfigError, match=r"ring 0 of polygon 0 is not closed"):
        from_dict(_geo(tmp_path, [ring[:-1] + [ring[1]]]))
    bad = [list(p) for p in ring]
    bad[2][0] = str(bad[2][0])
    with pytest.raises(ConfigError, match=r"position 2 of ring 0 of polygon 0 is not two or three"):
        from_dict(_geo(tmp_path, [bad]))
    for odd in ([True, 46.0], [9.0], [9.0, 46.0, 1.0, 2.0], [float("nan"), 46.0]):
        bad = [list(p) for p in ring]
        bad[1] = odd
        with pytest.raises(ConfigError, match=r"position 1 of ring 0"):
            from_dict(_geo(tmp_path, [bad]))
    with pytest.raises(ConfigError, match=r"fewer than 4 positions"):
        from_dict(_geo(tmp_path, [[ring[0], ring[1], ring[0]]]))
    # a third coordinate (altitude) is allowed and ignored: the same grid as without it
    flat = from_dict(_geo(tmp_path, [ring]))
    high = from_dict(_geo(tmp_path, [[[*p, 412.0] for p in ring]]))
    from possearch.world.build import world

    assert np.array_equal(world(flat).grid.active, world(high).grid.active)


def test_a_polygon_of_too_many_vertices_is_refused_with_the_reason(tmp_path):
    pytest.importorskip("shapely")
    n = 200_001
    t = np.linspace(0.0, 2 * np.pi, n)
    ring = np.stack([9.0 + 0.05 * np.cos(t), 46.0 + 0.03 * np.sin(t)], axis=1).tolist()
    ring[-1] = ring[0]
    with pytest.raises(ConfigError, match=r"more than 200000 vertices .*simplif"):
        from_dict(_geo(tmp_path, [ring]))


def _raster(tmp_path, values, dtype="float32"):
    import rasterio

    from possearch.geo.area import load_area, north_up
    from tests.test_geo import write_polygon

    frame = load_area(str(write_polygon(tmp_path / "a.geojson")), 1000.0, None, 10**6)
    path = tmp_path / f"r{abs(hash(values.tobytes())) % 10**8}.tif"
    t = north_up(frame.x0, frame.y0 + 9000.0, 500.0)
    with rasterio.open(path, "w", driver="GTiff", height=values.shape[0], width=values.shape[1],
                       count=1, dtype=dtype, crs="EPSG:32632", transform=t) as dst:  # fmt: skip
        dst.write(values.astype(dtype), 1)
    return path, frame


@pytest.mark.parametrize("value", [np.inf, -np.inf, -0.3, 1.7])
def test_raster_pixels_that_are_not_probabilities_on_active_cells_are_refused(tmp_path, value):
    """500 m pixels, 2 x 2 per 1 km cell, north row first: a 2 x 2 patch of ``value`` on an
    active cell is refused naming its first pixel; the same patch in the hole (inactive
    cells, SPEC §10.9) is accepted, as those cells are never searched."""
    pytest.importorskip("rasterio")
    from tests.test_geo import geo_dict

    px = np.full((18, 20), 0.2)
    px[2:4, 2:4] = value  # grid row 7, columns 1: inside the square, outside the hole
    path, frame = _raster(tmp_path, px)
    assert frame.mask[7, 1]
    says = r".*(outside \[0, 1\]|not finite), and lies on active cell 71 .*4 such"
    with pytest.raises(ConfigError, match=r"^prior.raster: pixel \(row 2, column 2\) is " + says):
        from_dict(geo_dict(tmp_path, prior={"raster": str(path)}))
    px = np.full((18, 20), 0.2)
    px[12:14, 10:12] = value  # grid row 2, column 5: in the hole
    path, frame = _raster(tmp_path, px)
    assert not frame.mask[2, 5]
    sc = from_dict(geo_dict(tmp_path, prior={"raster": str(path)}))
    from possearch.world.build import world

    assert world(sc).prior_interval is not None


def test_a_complex_raster_is_refused(tmp_path):
    pytest.importorskip("rasterio")
    from tests.test_geo import geo_dict

    path, _ = _raster(tmp_path, np.full((18, 20), 0.2 + 0.1j), dtype="complex64")
    with pytest.raises(ConfigError, match=r"^prior.raster: values of type complex64, not real"):
        from_dict(geo_dict(tmp_path, prior={"raster": str(path)}))


def test_input_file_errors_name_the_key_in_the_cli(tmp_path):
    d = small_dict()
    d["area"]["mask_file"] = ZERO
    cfg = tmp_path / "c.toml"
    cfg.write_text(tomli_w.dumps(d))
    one_line(cli("run", "--config", str(cfg), "--out", str(tmp_path / "o")),
             "area.mask_file", "not a regular file")  # fmt: skip
    assert not Path(tmp_path / "o" / "steps.csv").exists()


# -- 3. the viewer on a damaged history --------------------------------------------------------
@pytest.fixture(scope="module")
def history(tmp_path_factory) -> bytes:
    from possearch.outputs import fly_and_write

    out = tmp_path_factory.mktemp("run")
    fly_and_write(from_dict(small_dict()), "possibilistic", 0, out, steps=4, figures=False)
    return (out / "history.npz").read_bytes()


def _rewrite(good: bytes, path: Path, **members) -> Path:
    """``good`` with some members replaced (``None``: dropped)."""
    import io
    import zipfile

    src = zipfile.ZipFile(io.BytesIO(good))
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for info in src.infolist():
            key = info.filename.removesuffix(".npy")
            if key in members:
                if members[key] is not None:
                    buf = io.BytesIO()
                    np.save(buf, members[key], allow_pickle=False)
                    z.writestr(info.filename, buf.getvalue())
            else:
                z.writestr(info.filename, src.read(info))
        have = {i.filename.removesuffix(".npy") for i in src.infolist()}
        for key in set(members) - have:
            buf = io.BytesIO()
            np.save(buf, members[key], allow_pickle=False)
            z.writestr(f"{key}.npy", buf.getvalue())
    return path


def _view(path: Path):
    from possearch.errors import ExperimentError
    from possearch.report.viewer import payload

    with pytest.raises(ExperimentError, match=r"not a possearch history") as err:
        payload(path.parent)
    assert "\n" not in str(err.value)
    return str(err.value)


def _damaged(tmp_path, data: bytes) -> Path:
    d = tmp_path / f"d{len(list(tmp_path.iterdir()))}"
    d.mkdir()
    (d / "history.npz").write_bytes(data)
    return d / "history.npz"


def test_the_viewer_refuses_damaged_histories_in_one_line(tmp_path, history):
    from possearch.report.viewer import payload

    good = _damaged(tmp_path, history)
    assert payload(good.parent)["frames"] == 4  # the good one reads
    _view(_damaged(tmp_path, b""))
    for share in (0.1, 0.5, 0.99):
        _view(_damaged(tmp_path, history[: int(len(history) * share)]))
    scribbled = bytearray(history)
    rng = np.random.default_rng(5)
    for i in rng.integers(200, len(history) - 200, 40):
        scribbled[i] ^= 0xFF
    _view(_damaged(tmp_path, bytes(scribbled)))
    d = tmp_path / "zero_d"
    d.mkdir()
    says = _view(_rewrite(history, d / "history.npz", layers=np.array(3, dtype=np.uint8)))
    assert "'layers'" in says
    d = tmp_path / "rings"
    d.mkdir()
    deep = "[" * 100_000 + "]" * 100_000
    assert "rings" in _view(_rewrite(history, d / "history.npz", rings=np.array(deep)))
    d = tmp_path / "extra"
    d.mkdir()
    assert "unknown member" in _view(_rewrite(history, d / "history.npz", evil=np.zeros(3)))
    d = tmp_path / "missing"
    d.mkdir()
    assert "missing member 'poses'" in _view(_rewrite(history, d / "history.npz", poses=None))
    d = tmp_path / "unfit"
    d.mkdir()
    assert "'mask'" in _view(_rewrite(history, d / "history.npz", mask=np.ones((3, 3), bool)))
    r = cli("view", str(tmp_path / "d1"))
    one_line(r, "not a possearch history")


def test_the_viewer_refuses_a_zip_bomb_and_a_lying_header_before_inflating(tmp_path, history):
    import io
    import resource
    import zipfile

    # a member that declares 11.2 GiB in its .npy header but holds a few bytes
    d = tmp_path / "liar"
    d.mkdir()
    head = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        head, {"descr": "|u1", "fortran_order": False, "shape": (1000, 2, 6_000_000)}
    )
    with zipfile.ZipFile(d / "history.npz", "w", zipfile.ZIP_DEFLATED) as z:
        src = zipfile.ZipFile(io.BytesIO(history))
        for info in src.infolist():
            body = head.getvalue() + b"\0" * 64 if info.filename == "layers.npy" else src.read(info)
            z.writestr(info.filename, body)
    assert "truncated or padded" in _view(d / "history.npz")
    # a member of 600 MiB of zeros (under 1 MiB compressed)
    d = tmp_path / "bomb"
    d.mkdir()
    with zipfile.ZipFile(d / "history.npz", "w", zipfile.ZIP_DEFLATED) as z:
        src = zipfile.ZipFile(io.BytesIO(history))
        for info in src.infolist():
            if info.filename != "layers.npy":
                z.writestr(info.filename, src.read(info))
        with z.open("layers.npy", "w", force_zip64=True) as fh:
            chunk = bytes(2**20)
            for _ in range(600):
                fh.write(chunk)
    assert (d / "history.npz").stat().st_size < 4 * 2**20
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    assert "inflate beyond" in _view(d / "history.npz")
    grown_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
    assert grown_kib < 100 * 1024  # nothing of the 600 MiB was inflated


# -- 4. the database check and repair ----------------------------------------------------------
def _experiment(tmp_path: Path, kind: str = "experiment") -> tuple[Path, list[str]]:
    import sqlite3  # noqa: F401

    cfg = write_small(tmp_path / "s.toml")
    out = tmp_path / kind
    if kind == "sweep":
        base = ["sweep", "--config", str(cfg), "--set", "search.tau=0.7,0.8"]
    else:
        base = ["experiment", "--config", str(cfg)]
    base += ["--methods", "bayes-mid,possibilistic", "--runs", "3", "--steps", "4", "--out",
             str(out), "--workers", "1", "--no-figures", "--quiet"]  # fmt: skip
    r = cli(*base)
    assert r.returncode == 0, r.stderr
    return out, base


def _sql(out: Path, sql: str) -> None:
    import sqlite3

    con = sqlite3.connect(out / "runs.sqlite")
    con.execute(sql)
    con.commit()
    con.close()


@pytest.mark.parametrize(
    "sql",
    [
        "UPDATE steps SET k = 'x' WHERE run = 2 AND method = 'bayes-mid' AND k = 2",
        "UPDATE steps SET k = k + 1000 WHERE run = 2 AND method = 'bayes-mid'",
        "UPDATE steps SET drone = 7 WHERE run = 1 AND method = 'possibilistic' AND k = 1",
        "UPDATE estimates SET x_m = 'far' WHERE run = 0",
    ],
)
def test_out_of_range_steps_are_damage_that_repair_fixes(tmp_path, sql):
    out, base = _experiment(tmp_path)
    ref = {p.name: p.read_bytes() for p in out.iterdir() if p.suffix == ".csv"}
    _sql(out, sql)
    assert "estimates" not in sql or _has_estimates(out)  # the damage is real
    for args in (("report", str(out)), (*base, "--resume")):
        one_line(cli(*args), "damaged database", f"possearch repair {out}")
    r = cli("repair", str(out))
    assert r.returncode == 0 and "dropped 1" in r.stdout, r.stdout + r.stderr
    assert "continue with possearch experiment" in r.stdout
    r = cli(*base, "--resume")
    assert r.returncode == 0, r.stderr
    for name, data in ref.items():
        assert (out / name).read_bytes() == data, name


def _has_estimates(out: Path) -> bool:
    import sqlite3

    con = sqlite3.connect(out / "runs.sqlite")
    try:
        return con.execute("SELECT count(*) FROM estimates WHERE run = 0").fetchone()[0] > 0
    finally:
        con.close()


def test_a_repair_that_cannot_help_says_so_and_leaves_nothing(tmp_path):
    out, base = _experiment(tmp_path)
    _sql(out, "UPDATE meta SET value = 'abc' WHERE key = 'steps'")
    before = sorted(p.name for p in out.iterdir())
    one_line(cli("repair", str(out)), "cannot repair", "meta.steps is not a whole number")
    assert sorted(p.name for p in out.iterdir()) == before  # no .repaired, no .damaged


def test_repair_keeps_every_earlier_damaged_file_and_names_the_sweep_command(tmp_path):
    out, base = _experiment(tmp_path, "sweep")
    planted = out / "runs.sqlite.damaged"
    planted.write_bytes(b"the user's own file")
    _sql(out, "UPDATE steps SET k = k + 1000 WHERE run = 2 AND method = 'bayes-mid'")
    r = cli("repair", str(out))
    assert r.returncode == 0, r.stderr
    assert "runs.sqlite.damaged.1" in r.stdout and "continue with possearch sweep" in r.stdout
    assert planted.read_bytes() == b"the user's own file"
    assert (out / "runs.sqlite.damaged.1").exists()
    r = cli(*base, "--resume")
    assert r.returncode == 0, r.stderr


# -- 7. no overwrites ----------------------------------------------------------------------------
def _run_dir(tmp_path: Path) -> Path:
    cfg = write_small(tmp_path / "s.toml")
    out = tmp_path / "run"
    r = cli("run", "--config", str(cfg), "--steps", "3", "--out", str(out), "--no-figures",
            "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    return out


def test_view_writes_only_new_paths_or_its_own_pages(tmp_path):
    import os
    import stat

    run = _run_dir(tmp_path)
    assert cli("view", str(run)).returncode == 0
    assert cli("view", str(run)).returncode == 0  # its own page: replaced
    mine = tmp_path / "notes.html"
    mine.write_text("<html>my notes</html>")
    one_line(cli("view", str(run), "--out", str(mine)), "not written by possearch", "--force")
    assert mine.read_text() == "<html>my notes</html>"
    assert cli("view", str(run), "--out", str(mine), "--force").returncode == 0
    assert b"<title>possearch: " in mine.read_bytes()[:512]
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    one_line(cli("view", str(run), "--out", str(fifo), "--force"), "not a regular file")
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    node = tmp_path / "full"
    try:
        os.mknod(node, stat.S_IFCHR | 0o600, os.makedev(1, 7))  # a twin of /dev/full
    except PermissionError:
        node = Path("/dev/full")  # not root: only a device we cannot replace anyway
    one_line(cli("view", str(run), "--out", str(node)), "not a regular file")
    assert stat.S_ISCHR(os.lstat(node).st_mode)
    (tmp_path / "elsewhere").write_text("x")
    link = tmp_path / "link.html"
    link.symlink_to(tmp_path / "elsewhere")
    one_line(cli("view", str(run), "--out", str(link)), "symbolic link")
    assert link.is_symlink() and (tmp_path / "elsewhere").read_text() == "x"
    one_line(cli("view", str(run), "--out", str(run / "history.npz"), "--force"), "history")


def test_compare_never_writes_over_a_users_file_or_into_its_inputs(tmp_path):
    cfg = write_small(tmp_path / "s.toml")
    dirs = []
    for n in (1, 2):
        out = tmp_path / f"d{n}"
        r = cli("experiment", "--config", str(cfg), "--methods", "possibilistic", "--runs", "2",
                "--steps", "3", "--set", f"drone.count={n}", "--out", str(out), "--workers", "1",
                "--no-figures", "--quiet")  # fmt: skip
        assert r.returncode == 0, r.stderr
        dirs.append(str(out))
    one_line(cli("compare", *dirs, "--out", dirs[0], "--no-figures"), "is one of the experiments")
    dest = tmp_path / "cmp"
    dest.mkdir()
    (dest / "compare.csv").write_text("my,own,table\n")
    one_line(cli("compare", *dirs, "--out", str(dest), "--no-figures"), "compare.csv",
             "not written by possearch")  # fmt: skip
    assert (dest / "compare.csv").read_text() == "my,own,table\n"
    assert cli("compare", *dirs, "--out", str(dest), "--no-figures", "--force").returncode == 0
    assert cli("compare", *dirs, "--out", str(dest), "--no-figures").returncode == 0  # its own
    assert (dest / "compare.csv").read_text().startswith("time_s,")


# -- 5. a full disk during a sweep ---------------------------------------------------------------
def test_a_disk_filling_at_any_moment_of_a_sweep_is_one_line_and_resumes(tmp_path):
    """A 3 MiB tmpfs filled to leave 16 KiB .. 1.5 MiB: the sweep stops at a different
    moment each time (creating the database, reading it, committing a run, writing the
    report), always in one line with exit 2; freed, ``--resume`` ends with the outputs of
    an undisturbed sweep."""
    from tests.test_hardening import _fill, _mount, _umount

    cfg = write_small(tmp_path / "s.toml")
    args = ["--config", str(cfg), "--set", "search.tau=0.6,0.7,0.8,0.9", "--methods",
            "possibilistic,bayes-true", "--runs", "4", "--steps", "30", "--workers", "1",
            "--quiet", "--no-figures"]  # fmt: skip
    ref = tmp_path / "ref"
    assert cli("sweep", *args, "--out", str(ref)).returncode == 0
    want = (ref / "sweep.csv").read_bytes()
    mnt = tmp_path / "disk"
    _mount(mnt, "3m")
    try:
        stopped = 0
        for kb in (16, 48, 64, 72, 160, 700, 1500):
            out = mnt / f"sw{kb}"
            _fill(mnt, kb * 1024)
            r = cli("sweep", *args, "--out", str(out))
            (mnt / "filler").unlink()
            assert "Traceback" not in r.stderr, (kb, r.stderr[-3000:])
            if r.returncode == 0:
                continue
            stopped += 1
            one_line(r)
            if (out / "runs.sqlite").exists():
                r = cli("sweep", *args, "--out", str(out), "--resume")
                assert r.returncode == 0, (kb, r.stderr)
                assert (out / "sweep.csv").read_bytes() == want, kb
            for p in out.glob("*") if out.exists() else []:
                p.unlink()
        assert stopped >= 4  # the disk did fill at several moments
    finally:
        _umount(mnt)


# -- 6. huge sweeps: the plan and the report are linear in the points ---------------------------
def test_a_sweep_plan_parses_its_config_once_and_its_report_reads_the_points_once(
    tmp_path, monkeypatch
):
    """The 0.2 plan read and parsed the config file for every point, and its report read the
    whole points table and the set of finished runs again for every point (quadratic: a
    10 000-point sweep flew its first mission after 85 s here, its report would have taken
    most of an hour). Counted, not timed: one parse for the plan, one read of each table
    for the report, whatever the number of points."""
    import possearch.config.load as load_mod
    import possearch.experiment.sweep as sweep_mod
    from possearch.experiment.store import Store
    from possearch.report.sweep import load_sweep

    cfg = write_small(tmp_path / "s.toml")
    calls = {"parse": 0, "points": 0, "done": 0}
    real_parse = load_mod.parse_toml

    def parse(text, source):
        calls["parse"] += 1
        return real_parse(text, source)

    monkeypatch.setattr(sweep_mod, "parse_toml", parse)
    taus = ",".join(f"{0.5 + 0.01 * i:.2f}" for i in range(10))
    plan = sweep_mod.plan_sweep(config=cfg, sets=[f"search.tau={taus}", "search.zeta=0.7,0.8,0.9"],
                                methods="possibilistic", runs=1, steps=2)  # fmt: skip
    assert len(plan.points) == 30 and calls["parse"] == 1
    assert [p.scenario.search.tau for p in plan.points[:3]] == [0.5, 0.5, 0.5]
    out = tmp_path / "sw"
    r = cli("sweep", "--config", str(cfg), "--set", f"search.tau={taus}", "--set",
            "search.zeta=0.7,0.8,0.9", "--methods", "possibilistic", "--runs", "1", "--steps",
            "2", "--workers", "1", "--out", str(out), "--quiet", "--no-figures")  # fmt: skip
    assert r.returncode == 0, r.stderr
    for name in ("points", "done"):
        real = getattr(Store, name)

        def counted(self, *a, _real=real, _name=name, **k):
            calls[_name] += 1
            return _real(self, *a, **k)

        monkeypatch.setattr(Store, name, counted)
    store = Store.open_readonly(out / "runs.sqlite")
    try:
        data = load_sweep(out, store)
    finally:
        store.close()
    assert len(data.points) == 30 and calls["points"] == 1 and calls["done"] == 1


# -- 10. expensive inputs are said ----------------------------------------------------------------
def test_an_area_of_parts_far_apart_is_warned_of_with_the_reason(tmp_path):
    pytest.importorskip("shapely")
    from possearch.geo.area import load_area

    def square(lon, lat, side=0.5):
        return [[[lon, lat], [lon + side, lat], [lon + side, lat + side], [lon, lat + side],
                 [lon, lat]]]  # fmt: skip

    path = tmp_path / "two.geojson"
    parts = [square(9.0, 46.0), square(150.0, -33.0)]
    path.write_text(json.dumps({"type": "MultiPolygon", "coordinates": parts}))
    with pytest.warns(UserWarning, match=r"holds \d+ cells of which \d+ .* search each part"):
        frame = load_area(str(path), 10_000.0, 3857, 5 * 10**7)
    assert frame.nx * frame.ny > 1_000_000 and frame.mask.sum() < 100
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # one compact area: no warning
        p1 = tmp_path / "one.geojson"
        p1.write_text(json.dumps({"type": "Polygon", "coordinates": square(9.0, 46.0)}))
        load_area(str(p1), 1000.0, None, 5 * 10**7)
