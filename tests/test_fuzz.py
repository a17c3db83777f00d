"""Issue 4: random and mutated configs and flags never crash the CLI.

Each example must either succeed (exit 0) or exit 2 with exactly one line
``error: <key>: ...``; never a traceback (an exception out of ``main``), never exit 1.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import os

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from possearch import cli
from possearch.config.presets import preset_dict
from tests.conftest import small_dict

_counter = itertools.count()
#: examples per fuzz test scale with POSSEARCH_FUZZ (default 150: 600 + 300 + 300 in CI)
FUZZ = int(os.environ.get("POSSEARCH_FUZZ", "150"))

scalars = st.one_of(
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, -1, 0.0, 1.0, -0.0, 1e-300, 1e300, 0.5, 2.0, math.nan, math.inf]),
    st.booleans(),
    st.text(max_size=8),
    st.sampled_from(["gaussian", "table", "corners", "uniform", "combined", "paper", "exact"]),
)
values = st.one_of(
    scalars,
    st.lists(scalars, max_size=4),
    st.dictionaries(st.text(max_size=6), scalars, max_size=3),
)


def _paths(d, prefix=()):
    for k, v in d.items():
        yield (*prefix, k)
        if isinstance(v, dict):
            yield from _paths(v, (*prefix, k))


@st.composite
def mutated(draw):
    base = draw(st.sampled_from([small_dict(), preset_dict("paper")]))
    doc = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_paths(doc))
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        action = draw(st.sampled_from(["replace", "delete", "add", "scale"]))
        if action == "replace":
            parent[path[-1]] = draw(values)
        elif action == "delete":
            del parent[path[-1]]
        elif action == "add":
            parent[draw(st.text(min_size=1, max_size=10))] = draw(values)
        elif isinstance(parent[path[-1]], int | float) and not isinstance(parent[path[-1]], bool):
            parent[path[-1]] = parent[path[-1]] * draw(st.sampled_from([-1, 0, 0.001, 7, 1e6]))
    return doc


def _check(argv, capsys):
    try:
        code = cli.main(argv)
    except SystemExit as exc:  # argparse: --help, or a usage error
        code = exc.code
    out = capsys.readouterr()
    assert code in (0, 2), (argv, code, out.err)
    if code == 2:
        lines = [x for x in out.err.splitlines() if x.strip() and not x.startswith("warning:")]
        assert len(lines) == 1 and lines[0].startswith("error: "), out.err
    return code


@settings(max_examples=FUZZ * 4, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(doc=mutated())
def test_mutated_toml_configs(doc, tmp_path, capsys):
    path = tmp_path / f"c{next(_counter)}.toml"
    try:
        text = tomli_w.dumps(doc)
    except (TypeError, ValueError):  # not representable as TOML (e.g. empty key)
        return
    path.write_text(text, encoding="utf-8")
    code = _check(["config", "--config", str(path)], capsys)
    if code == 0:  # a valid scenario also flies
        _check(
            [
                "run",
                "--config",
                str(path),
                "--steps",
                "2",
                "--out",
                str(tmp_path / f"o{next(_counter)}"),
                "--no-figures",
                "--quiet",
            ],
            capsys,
        )


@settings(max_examples=FUZZ * 2, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    text=st.one_of(
        st.text(max_size=200),
        st.sampled_from(
            [
                "[area\n",
                "area = 5",
                "[area]\nwidth_m = 'x'",
                "preset = 3",
                "preset = 'paper'\n[x]\n",
                "\x00",
                "[[area]]\nwidth_m = 1",
                "preset = 'paper'\n[sensor.pd_true]\nkind = 'table'",
            ]
        ),
    )
)
def test_random_toml_text(text, tmp_path, capsys):
    path = tmp_path / f"t{next(_counter)}.toml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    _check(["config", "--config", str(path)], capsys)


flag_values = st.sampled_from(
    [
        "0",
        "1",
        "-3",
        "2.5",
        "x",
        "",
        "paper",
        "paper-lowfa",
        "possibilistic",
        "bayes-true",
        "bayes-x",
        "local:0",
        "local:2x",
        "tcp://",
        "1e3",
        "99999999999999999999",
    ]
)


@settings(max_examples=FUZZ * 2, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    cmd=st.sampled_from(["run", "experiment", "config", "report", "presets", "methods", "bad"]),
    flags=st.lists(
        st.tuples(
            st.sampled_from(
                [
                    "--preset",
                    "--method",
                    "--methods",
                    "--seed",
                    "--steps",
                    "--runs",
                    "--workers",
                    "--scheduler",
                    "--config",
                    "--resume",
                    "--quiet",
                    "--animate",
                    "--no-figures",
                    "--stop",
                    "--force",
                    "--bogus",
                ]
            ),
            flag_values,
        ),
        max_size=5,
    ),
)
def test_random_flag_combinations(cmd, flags, tmp_path, capsys):
    argv = [cmd]
    for flag, value in flags:
        argv.append(flag)
        if flag not in (
            "--resume",
            "--quiet",
            "--animate",
            "--no-figures",
            "--stop",
            "--force",
            "--bogus",
        ):
            argv.append(value)
    if cmd in ("run", "experiment"):
        argv += ["--out", str(tmp_path / f"f{next(_counter)}"), "--no-figures"]
        # keep valid combinations quick: tiny missions only
        argv += ["--steps", "1"]
        if cmd == "experiment":
            argv += ["--runs", "1", "--workers", "1"]
    if cmd == "report":
        argv.append(str(tmp_path / "nothing-here"))
    _check(argv, capsys)


@pytest.mark.parametrize("text", ["[sensor]\nfalse_alarm = nan", "[area]\nwidth_m = inf"])
def test_non_finite_numbers_named(text, tmp_path, capsys):
    path = tmp_path / "n.toml"
    path.write_text('preset = "paper"\n' + text, encoding="utf-8")
    assert _check(["config", "--config", str(path)], capsys) == 2


# -- issue 10: nesting depth, extreme floats, --set, path shapes ------------------------------
extreme = st.one_of(
    st.sampled_from([1e-300, 5e-324, 1e308, -1e308, 1e-9, 1e29, 2.0**63, -(2.0**63)]),
    st.floats(min_value=-1e300, max_value=1e300, allow_nan=False),
)
keys = st.sampled_from(
    [
        "area.cell_size_m", "area.width_m", "sensor.max_range_m", "sensor.false_alarm",
        "sensor.pd_a.sigma_m", "drone.scan_interval_s", "drone.speed_mps", "drone.count",
        "prior.lo", "prior.hi", "fleet.min_separation_m", "search.tau", "ospa.order",
        "targets.count", "drone.durations_s",
    ]
)  # fmt: skip


@settings(max_examples=FUZZ * 2, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(sets=st.lists(st.tuples(keys, st.one_of(extreme, st.text(max_size=5))), max_size=3))
def test_extreme_values_through_set(sets, tmp_path, capsys):
    args = [
        a for k, v in sets for a in ("--set", f"{k}={v!r}" if isinstance(v, str) else f"{k}={v}")
    ]  # noqa: E501
    _check(["config", "--preset", "paper", *args], capsys)


@settings(max_examples=FUZZ, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(depth=st.integers(10, 1200), kind=st.sampled_from(["array", "table", "dotted"]))
def test_deep_nesting_is_one_line(depth, kind, tmp_path, capsys):
    if kind == "array":
        text = "x = " + "[" * depth + "]" * depth
    elif kind == "table":
        text = "[" + ".".join(["a"] * depth) + "]\nv = 1"
    else:
        text = ".".join(["a"] * depth) + " = 1"
    path = tmp_path / f"deep{next(_counter)}.toml"
    path.write_text(text, encoding="utf-8")
    _check(["config", "--config", str(path)], capsys)


@settings(max_examples=FUZZ // 3, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    name=st.one_of(
        st.text(min_size=1, max_size=300).filter(lambda s: "\x00" not in s),
        st.sampled_from(["/dev/null", "/proc/self", "x" * 300, "a/" * 200, "..", "."]),
    )
)
def test_out_path_shapes(name, tmp_path, capsys):
    out = name if name.startswith("/") else str(tmp_path / name)
    _check(["run", "--preset", "paper", "--steps", "1", "--no-figures", "--quiet", "--force",
            "--out", out], capsys)  # fmt: skip


# -- issue 25: the inputs added in 0.2, fuzzed in process (only possearch's own errors) ------
_set_text = st.one_of(
    st.text(max_size=30),
    st.sampled_from(["0.5", "[1, 2]", '"line"', "line", "{a = 1}", "1e999", "nan", "0x1F"]),
).flatmap(lambda base: st.tuples(st.just(base), st.text(max_size=12)))


@settings(max_examples=FUZZ * 2, deadline=None)
@given(_set_text)
def test_set_values_are_one_value_or_one_error(pair):
    from possearch import ConfigError
    from possearch.config.overrides import parse_value, sets_to_dict
    from possearch.experiment.sweep import split_values

    base, tail = pair
    for text in (base, base + tail, base + "\n" + tail):
        for fn in (parse_value, split_values, lambda t: sets_to_dict([f"search.tau={t}"])):
            try:
                fn(text)
            except ConfigError as exc:
                assert "\n" not in str(exc)


def _mutate_bytes(data: bytes, ops) -> bytes:
    b = bytearray(data)
    for kind, where, value in ops:
        i = where % max(1, len(b))
        if kind == 0:
            if b:  # (a short file may be all deleted by then)
                b[i] = value
        elif kind == 1:
            del b[i : i + value]
        else:
            b[i:i] = bytes([value]) * (value % 7 + 1)
    return bytes(b)


_ops = st.lists(st.tuples(st.integers(0, 2), st.integers(0, 10**9), st.integers(0, 255)),
                min_size=1, max_size=6)  # fmt: skip


@pytest.fixture(scope="module")
def good_history(tmp_path_factory) -> bytes:
    from possearch import from_dict
    from possearch.outputs import fly_and_write

    out = tmp_path_factory.mktemp("fuzzrun")
    fly_and_write(from_dict(small_dict()), "possibilistic", 0, out, steps=3, figures=False)
    return (out / "history.npz").read_bytes()


@settings(max_examples=FUZZ * 2, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(_ops)
def test_mutated_histories_are_read_or_refused_in_one_line(good_history, tmp_path, ops):
    from possearch.errors import ExperimentError
    from possearch.report.viewer import payload

    d = tmp_path / f"h{next(_counter)}"
    d.mkdir()
    (d / "history.npz").write_bytes(_mutate_bytes(good_history, ops))
    try:
        payload(d)
    except ExperimentError as exc:
        assert "\n" not in str(exc)


@pytest.mark.parametrize("flag, method", [(0x1, 8), (0x0, 99)])
def test_an_encrypted_or_unknown_compression_member_is_one_line(good_history, tmp_path,
                                                                 flag, method):  # fmt: skip
    """What the fuzzer found on one interpreter: a member flagged encrypted (zipfile asks for
    a password: RuntimeError) or of an unknown compression (NotImplementedError)."""
    import struct

    from possearch.errors import ExperimentError
    from possearch.report.viewer import payload

    data = bytearray(good_history)
    for sig, at in ((b"PK\x03\x04", 6), (b"PK\x01\x02", 8)):  # local and central headers
        i = data.find(sig)
        bits, comp = struct.unpack_from("<HH", data, i + at)
        struct.pack_into("<HH", data, i + at, bits | flag, method)
    d = tmp_path / "h"
    d.mkdir()
    (d / "history.npz").write_bytes(bytes(data))
    with pytest.raises(ExperimentError, match="not a possearch history") as info:
        payload(d)
    assert "\n" not in str(info.value)


@pytest.fixture(scope="module")
def good_geojson(tmp_path_factory) -> bytes:
    from tests.test_geo import write_polygon

    return write_polygon(tmp_path_factory.mktemp("g") / "a.geojson").read_bytes()


@settings(max_examples=FUZZ * 2, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(_ops)
def test_mutated_geojson_is_read_or_refused_in_one_line(good_geojson, tmp_path, ops):
    from possearch import ConfigError
    from possearch.geo.area import read_polygon

    path = tmp_path / f"g{next(_counter)}.geojson"
    path.write_bytes(_mutate_bytes(good_geojson, ops))
    try:
        read_polygon(str(path))
    except ConfigError as exc:
        assert "\n" not in str(exc)


@settings(max_examples=FUZZ, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(st.text(max_size=200), _ops)
def test_random_grid_files_are_planned_or_refused_in_one_line(tmp_path, text, ops):
    from possearch import ConfigError
    from possearch.experiment.sweep import plan_sweep

    good = b'preset = "paper"\nruns = 1\n[axes]\n"search.tau" = [0.7, 0.8]\n'
    path = tmp_path / f"grid{next(_counter)}.toml"
    path.write_bytes(_mutate_bytes(good, ops) if text == "" else text.encode("utf-8", "replace"))
    try:
        plan_sweep(grid=path)
    except ConfigError as exc:
        assert "\n" not in str(exc)


@pytest.fixture(scope="module")
def good_raster(tmp_path_factory):
    """A valid 20 x 18 GeoTIFF prior over the square of tests/test_geo.py, and its frame."""
    from tests.test_hardening03 import _raster

    d = tmp_path_factory.mktemp("r")
    path, frame = _raster(d, np.full((18, 20), 0.2))
    return path.read_bytes(), frame


@settings(max_examples=FUZZ * 2, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(_ops)
def test_mutated_rasters_are_read_or_refused_in_one_line(good_raster, tmp_path, ops):
    """Scribbled, truncated and grown GeoTIFFs (issue 25): a prior on the grid, or one
    ConfigError line naming prior.raster; never a traceback from GDAL or NumPy."""
    from possearch import ConfigError
    from possearch.geo.raster import resample

    data, frame = good_raster
    path = tmp_path / f"r{next(_counter)}.tif"
    path.write_bytes(_mutate_bytes(data, ops))
    try:
        out = resample("prior.raster", str(path), frame)
    except ConfigError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("prior.raster: ")
    else:
        assert out.shape == (frame.ny, frame.nx)


@settings(max_examples=FUZZ * 2, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(_ops, st.booleans())
def test_mutated_searched_tracks_are_read_or_refused_in_one_line(tmp_path, ops, gpx):
    """Earlier searches (issue 22) as mutated GPX or GeoJSON: tracks, or one error line."""
    from possearch import ConfigError
    from possearch.geo.searched import read_tracks

    pts = "".join(f'<trkpt lat="{46 + i / 100}" lon="{9 + i / 50}"/>' for i in range(5))
    good = (f'<?xml version="1.0"?><gpx version="1.1" xmlns="http://www.topografix.com/GPX/1/1">'
            f"<trk><trkseg>{pts}</trkseg></trk></gpx>").encode() if gpx else json.dumps(
        {"type": "FeatureCollection", "features": [{"type": "Feature", "properties":
         {"spacing_m": 500}, "geometry": {"type": "LineString", "coordinates":
         [[9.0, 46.0], [9.1, 46.05]]}}]}).encode()  # fmt: skip
    path = tmp_path / f"t{next(_counter)}.{'gpx' if gpx else 'geojson'}"
    path.write_bytes(_mutate_bytes(good, ops))
    try:
        tracks = read_tracks(str(path), 500.0, None, 30.0, 0.0)
    except ConfigError as exc:
        assert "\n" not in str(exc)
    else:
        assert all(t.lonlat.ndim == 2 and t.lonlat.shape[1] == 2 for t in tracks)
