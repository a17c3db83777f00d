"""Sweeps (issue 12) and band positions (SPEC §10.4)."""

from __future__ import annotations

import csv
import os
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest
import tomli_w

from possearch.config.scenario import from_dict, load_config
from possearch.errors import ConfigError
from possearch.experiment.sweep import plan_sweep, split_values
from possearch.mission import fly, place_targets, run_mission
from possearch.records import STEP_COLUMNS
from possearch.seeding import streams
from possearch.world.build import world
from tests.conftest import small_dict
from tests.helpers import ROOT, as_foreground, cli, committed, write_small

STEPS = 12
#: the upper band curve is cut by max_range_m (warned about; expected at high t here)
pytestmark = pytest.mark.filterwarnings("ignore:the true curve")


def _with(**sensor) -> dict:
    d = small_dict()
    d["sensor"].update(sensor)
    return d


def _same_searcher(sc, a: str, b: str, steps: int = STEPS) -> None:
    """Methods ``a`` and ``b`` fly byte-identical missions on the same streams."""
    s = streams(7, 3, "shared")
    targets = place_targets(s.targets, sc)
    out = []
    for m in (a, b):
        rng = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(3, 1)))
        res = run_mission(sc, m, targets, rng, steps=steps, stop_epsilon=0.0)
        out.append(res)
    for c in STEP_COLUMNS:
        assert out[0].columns[c].tobytes() == out[1].columns[c].tobytes(), c


@pytest.mark.parametrize(("t", "fixed"), [(0.0, "bayes-lo"), (0.5, "bayes-mid"), (1.0, "bayes-hi")])
def test_mixture_member_is_the_fixed_curve_searcher_it_names(t, fixed):
    sc = from_dict(_with(band_position=t))
    _same_searcher(sc, "bayes-true", fixed)


def test_mixture_member_between_the_edges_is_not_a_fixed_curve():
    sc = from_dict(_with(band_position=0.25))
    d = np.linspace(0, 4000, 81)
    lo, hi = world(sc).band.bounds(d)
    np.testing.assert_allclose(world(sc).true_curve(d), 0.75 * lo + 0.25 * hi, rtol=0, atol=1e-15)


def test_parameters_member_0_1_is_the_presets_true_curve_byte_for_byte():
    # small_dict: pd_true (1400, 368) = 0.9 (1200, 320) + 0.1 (3200, 800), like the paper's
    # (3500, 920) = 0.9 (3000, 800) + 0.1 (8000, 2000)
    base = from_dict(small_dict())
    member = from_dict(_with(band_position=0.1, band_family="parameters"))
    assert world(member).true_curve == world(base).true_curve
    for m in ("bayes-true", "possibilistic"):
        a, b = fly(base, m, 3, 2, STEPS), fly(member, m, 3, 2, STEPS)
        for c in STEP_COLUMNS:
            assert a.columns[c].tobytes() == b.columns[c].tobytes(), (m, c)
    paper = load_config(
        "paper", sets=["sensor.band_position=0.1", 'sensor.band_family="parameters"']
    )
    assert (world(paper).true_curve.mu_m, world(paper).true_curve.sigma_m) == (3500.0, 920.0)


def test_parameters_member_swaps_to_the_curve_lower_at_short_range():
    # pd_a given as the upper curve: t = 0 is still the curve lower at short range
    d = small_dict()
    d["sensor"]["pd_a"], d["sensor"]["pd_b"] = d["sensor"]["pd_b"], d["sensor"]["pd_a"]
    d["sensor"].update(band_position=0.0, band_family="parameters")
    assert (world(from_dict(d)).true_curve.mu_m, world(from_dict(d)).true_curve.sigma_m) == (
        1200.0,
        320.0,
    )


def test_band_position_errors_name_the_key_and_value():
    with pytest.raises(ConfigError, match=r"sensor\.band_position: .*got 1\.5"):
        from_dict(_with(band_position=1.5))
    with pytest.raises(ConfigError, match=r"sensor\.band_family: .*got 'param'"):
        from_dict(_with(band_family="param"))
    d = _with(band_position=0.3, band_family="parameters")
    d["sensor"]["pd_b"] = {"kind": "table", "range_m": [0.0, 4000.0], "pd": [1.0, 0.0]}
    with pytest.raises(ConfigError, match=r"sensor\.band_family: needs both band curves"):
        from_dict(d)
    d["sensor"].pop("band_family")
    d["search"]["profile_family"] = "parameters"
    with pytest.raises(ConfigError, match=r"search\.profile_family: needs both band curves"):
        from_dict(d)


def test_split_values():
    assert split_values("0.001,0.005") == [0.001, 0.005]
    assert split_values("[1, 2]") == [[1, 2]]
    assert split_values("[1, 2], [3]") == [[1, 2], [3]]
    assert split_values("line,spread") == ["line", "spread"]
    assert split_values('"a,b"') == ["a,b"]
    assert split_values("3") == [3]


def _small_cfg(tmp_path, **over):
    return write_small(tmp_path / "s.toml", **over)


def test_grid_is_the_cartesian_product_with_zips_and_fixed_sets(tmp_path):
    cfg = _small_cfg(tmp_path)
    grid = tmp_path / "g.toml"
    grid.write_text(
        tomli_w.dumps(
            {
                "config": "s.toml",
                "methods": ["bayes-true"],
                "runs": 3,
                "set": {"search.tau": 0.7},
                "axes": {"sensor.false_alarm": [0.001, 0.005]},
                "zip": {
                    "curve": {
                        "sensor.pd_b.mu_m": [3200.0, 3000.0],
                        "sensor.pd_b.sigma_m": [800.0, 700.0],
                    }
                },  # fmt: skip
            }
        )
    )
    plan = plan_sweep(grid=grid, sets=["drone.count=1,2"])
    assert cfg.exists() and len(plan.points) == 2 * 2 * 2
    assert plan.runs == 3 and plan.methods == ["bayes-true"]
    seen = set()
    for p in plan.points:
        s = p.scenario
        assert s.search.tau == 0.7
        assert (s.sensor.pd_b.mu_m, s.sensor.pd_b.sigma_m) in {(3200.0, 800.0), (3000.0, 700.0)}
        seen.add((s.sensor.false_alarm, s.sensor.pd_b.mu_m, s.drone.count))
    assert len(seen) == 8
    # first axis varies slowest
    assert [p.scenario.sensor.false_alarm for p in plan.points[:4]] == [0.001] * 4


def test_a_grid_with_one_invalid_value_is_refused_before_any_mission(tmp_path):
    cfg = _small_cfg(tmp_path)
    out = tmp_path / "sw"
    r = cli("sweep", "--config", str(cfg), "--set", "search.tau=0.5,0.8",
            "--set", "sensor.false_alarm=0.001,1.5", "--runs", "2", "--out", str(out))  # fmt: skip
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert "sensor.false_alarm" in r.stderr and "1.5" in r.stderr and "sweep point" in r.stderr
    assert not out.exists()
    with pytest.raises(ConfigError, match=r"zip\.c: lists of different lengths"):
        plan_sweep(config=cfg, grid=_grid(tmp_path, {"zip": {"c": {"search.tau": [0.5, 0.6],
                   "search.zeta": [0.8]}}}))  # fmt: skip
    with pytest.raises(ConfigError, match=r"search\.tau: appears on two axes"):
        plan_sweep(config=cfg, sets=["search.tau=0.5,0.6", "search.tau=0.7,0.8"])
    with pytest.raises(ConfigError, match=r"sensor\.false_alarm: is an axis of the sweep"):
        plan_sweep(preset="robustness", sets=["sensor.false_alarm=0.001"])
    with pytest.raises(ConfigError, match=r"sensor\.false_alrm: unknown key.*, at sweep point"):
        plan_sweep(config=cfg, sets=["sensor.false_alrm=0.1,0.2"])


def _grid(tmp_path, data):
    path = tmp_path / "grid.toml"
    path.write_text(tomli_w.dumps(data))
    return path


def _db_rows(db, point=None):
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        where = "" if point is None else f" WHERE point = {int(point)}"
        runs = con.execute(
            "SELECT method, run, seed, starts, targets, n_steps, n_drones FROM runs"
            f"{where} ORDER BY method, run"
        ).fetchall()
        steps = con.execute(
            f"SELECT method, run, {', '.join(STEP_COLUMNS)} FROM steps{where} "
            "ORDER BY method, run, k, drone"
        ).fetchall()
        return runs, steps
    finally:
        con.close()


def test_each_point_equals_the_experiment_with_its_settings_row_for_row(tmp_path):
    """A sweep over drone.count (issue 14) and F: every point is that experiment; run i has
    the same targets at every point (common random numbers)."""
    cfg = _small_cfg(tmp_path)
    m = "possibilistic,bayes-true"
    sw = tmp_path / "sw"
    r = cli("sweep", "--config", str(cfg), "--set", "drone.count=1,2", "--set",
            "sensor.false_alarm=0.005", "--methods", m, "--runs", "3", "--steps", str(STEPS),
            "--out", str(sw), "--quiet", "--no-figures", "--workers", "2")  # fmt: skip
    assert r.returncode == 0, r.stderr
    for point, count in ((0, 1), (1, 2)):
        ex = tmp_path / f"ex{count}"
        r = cli("experiment", "--config", str(cfg), "--set", f"drone.count={count}",
                "--methods", m, "--runs", "3", "--steps", str(STEPS), "--out", str(ex),
                "--quiet", "--no-figures", "--workers", "1")  # fmt: skip
        assert r.returncode == 0, r.stderr
        assert _db_rows(sw / "runs.sqlite", point) == _db_rows(ex / "runs.sqlite")
    runs0, _ = _db_rows(sw / "runs.sqlite", 0)
    runs1, _ = _db_rows(sw / "runs.sqlite", 1)
    assert [r[4] for r in runs0] == [r[4] for r in runs1]  # the same targets per run
    assert {r[6] for r in runs1} == {2}
    # a one-point sweep (no axis) is the experiment too
    one = tmp_path / "one"
    r = cli("sweep", "--config", str(cfg), "--set", "drone.count=2", "--methods", m, "--runs",
            "3", "--steps", str(STEPS), "--out", str(one), "--quiet", "--no-figures")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert _db_rows(one / "runs.sqlite") == _db_rows(tmp_path / "ex2" / "runs.sqlite")


def _read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_sweep_tables_match_a_naive_computation_from_the_steps(tmp_path):
    cfg = _small_cfg(tmp_path)
    out = tmp_path / "sw"
    methods = ["possibilistic", "bayes-true", "bayes-mid"]
    r = cli("sweep", "--config", str(cfg), "--set", "search.tau=0.6,0.9",
            "--methods", ",".join(methods), "--runs", "4", "--steps", str(STEPS),
            "--out", str(out), "--quiet", "--no-figures")  # fmt: skip
    assert r.returncode == 0, r.stderr
    con = sqlite3.connect(f"file:{out / 'runs.sqlite'}?mode=ro", uri=True)
    final = {}
    for p, meth, run, ospa in con.execute(
        "SELECT point, method, run, ospa_m FROM steps WHERE k = ? AND drone = 0", (STEPS,)
    ):
        final[(p, meth, run)] = ospa
    avg = dict(
        ((p, meth, run), v)
        for p, meth, run, v in con.execute(
            "SELECT point, method, run, avg(ospa_m) FROM steps WHERE drone = 0 "
            "GROUP BY point, method, run"
        )
    )
    con.close()
    rows = _read_csv(out / "sweep.csv")
    assert len(rows) == 2 * 3
    for row in rows:
        p, meth = int(row["point"]), row["method"]
        vals = [final[(p, meth, i)] for i in range(4)]
        assert float(row["final_ospa_m"]) == pytest.approx(np.mean(vals), abs=1e-6)
        assert float(row["avg_ospa_m"]) == pytest.approx(
            np.mean([avg[(p, meth, i)] for i in range(4)]), abs=1e-6
        )
        assert float(row["final_ospa_m_lo"]) <= float(row["final_ospa_m"])
    reg = _read_csv(out / "regret.csv")
    for row in reg:
        p, meth = int(row["point"]), row["method"]
        means = {m: np.mean([final[(p, m, i)] for i in range(4)]) for m in methods}
        best = min(methods, key=lambda m: means[m])
        assert row["best_final"] == best
        diff = [final[(p, meth, i)] - final[(p, best, i)] for i in range(4)]
        assert float(row["regret_final_m"]) == pytest.approx(np.mean(diff), abs=1e-6)
        assert float(row["regret_final_m"]) >= -1e-6  # the best has no regret, others >= 0
    report = (out / "report.md").read_text()
    assert "Minimax method" in report and "claims at each point" in report
    # report re-creates the tables byte for byte from the database
    before = {n: (out / n).read_bytes() for n in ("sweep.csv", "regret.csv", "report.md")}
    r = cli("report", str(out), "--no-figures")
    assert r.returncode == 0, r.stderr
    assert {n: (out / n).read_bytes() for n in before} == before


def _start_sweep(cfg, out, *args):
    return subprocess.Popen(
        [sys.executable, "-m", "possearch", "sweep", "--config", str(cfg), "--set",
         "search.tau=0.6,0.9", "--methods", "possibilistic,bayes-true", "--runs", "5",
         "--steps", str(STEPS), "--out", str(out), "--quiet", "--no-figures", "--workers",
         "2", *args],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        start_new_session=True, preexec_fn=as_foreground,
    )  # fmt: skip


@pytest.mark.slow
def test_resume_after_a_kill_mid_sweep_equals_the_uninterrupted_sweep(tmp_path):
    cfg = _small_cfg(tmp_path)
    ref = tmp_path / "ref"
    p = _start_sweep(cfg, ref)
    assert p.wait(timeout=300) == 0, p.communicate()[1]
    p.communicate()
    out = tmp_path / "killed"
    p = _start_sweep(cfg, out)
    db = out / "runs.sqlite"
    deadline = time.time() + 300
    while committed(db) < 7 and p.poll() is None and time.time() < deadline:
        time.sleep(0.005)
    os.killpg(p.pid, signal.SIGKILL)
    p.communicate(timeout=60)
    assert 7 <= committed(db) < 20  # really interrupted mid-sweep
    # a resume with another grid is refused, naming the point and key that differ
    r = cli("sweep", "--config", str(cfg), "--set", "search.tau=0.6,0.95", "--methods",
            "possibilistic,bayes-true", "--runs", "5", "--steps", str(STEPS), "--out", str(out),
            "--resume", "--quiet", "--no-figures")  # fmt: skip
    assert r.returncode == 2 and "search.tau" in r.stderr and "point 1" in r.stderr, r.stderr
    p = _start_sweep(cfg, out, "--resume")
    assert p.wait(timeout=300) == 0, p.communicate()[1]
    p.communicate()
    for point in (0, 1):
        assert _db_rows(db, point) == _db_rows(ref / "runs.sqlite", point)
    assert (out / "sweep.csv").read_bytes() == (ref / "sweep.csv").read_bytes()


def test_the_robustness_sweep_is_listed_and_plans_its_twenty_points():
    plan = plan_sweep(preset="robustness")
    assert len(plan.points) == 20 and plan.runs == 100
    assert plan.methods == ["possibilistic", "possibilistic-profile", "possibilistic-shared",
                            "bayes-true", "bayes-mid", "bayes-lo", "bayes-hi"]  # fmt: skip
    assert all(p.scenario.drone.start_jitter_m > 0 for p in plan.points)
    r = cli("presets")
    assert r.returncode == 0 and "robustness" in r.stdout


def test_sweep_report_figures_are_written(tmp_path):
    pytest.importorskip("matplotlib")
    cfg = _small_cfg(tmp_path)
    out = tmp_path / "sw"
    r = cli("sweep", "--config", str(cfg), "--set", "search.tau=0.6,0.9", "--set",
            "sensor.band_position=0,1", "--set", "sensor.false_alarm=0.001,0.005",
            "--methods", "possibilistic,bayes-true,bayes-lo", "--runs", "2", "--steps", "4",
            "--out", str(out), "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    for name in ("sweep_ospa.png", "sweep_regret.png"):
        assert (out / name).stat().st_size > 10_000
    report = (out / "report.md").read_text()
    # bayes-lo is matched at band_position 0, mismatched at 1
    assert "sensor.band_position=0; sensor.false_alarm=0.001 | " in report
    lines = [ln for ln in report.splitlines() if ln.startswith("| search.tau=0.6; sensor.band")]
    claim_rows = [ln for ln in lines if "holds" in ln or "fails" in ln]
    assert len(claim_rows) == 4
    assert all("none mismatched" in ln for ln in claim_rows if "band_position=0;" in ln)
    assert all("bayes-lo +" in ln or "bayes-lo -" in ln
               for ln in claim_rows if "band_position=1;" in ln)  # fmt: skip


@pytest.mark.slow
def test_a_sweep_on_a_local_dask_cluster_equals_the_process_pool(tmp_path):
    pytest.importorskip("distributed")
    cfg = _small_cfg(tmp_path)
    outs = []
    for name, how in (("pool", ["--workers", "2"]), ("dask", ["--scheduler", "local:2"])):
        out = tmp_path / name
        r = cli("sweep", "--config", str(cfg), "--set", "search.tau=0.6,0.9", "--methods",
                "possibilistic,bayes-true", "--runs", "3", "--steps", str(STEPS), "--out",
                str(out), "--quiet", "--no-figures", *how)  # fmt: skip
        assert r.returncode == 0, r.stderr
        outs.append(out)
    for point in (0, 1):
        assert _db_rows(outs[0] / "runs.sqlite", point) == _db_rows(outs[1] / "runs.sqlite", point)
    assert (outs[0] / "sweep.csv").read_bytes() == (outs[1] / "sweep.csv").read_bytes()


@pytest.mark.slow
def test_ctrl_c_stops_a_sweep_in_one_line_and_resume_completes(tmp_path):
    cfg = _small_cfg(tmp_path)
    ref = tmp_path / "ref"
    p = _start_sweep(cfg, ref)
    assert p.wait(timeout=300) == 0, p.communicate()[1]
    p.communicate()
    out = tmp_path / "int"
    p = _start_sweep(cfg, out)
    deadline = time.time() + 300
    while committed(out / "runs.sqlite") < 3 and p.poll() is None and time.time() < deadline:
        time.sleep(0.005)
    os.killpg(p.pid, signal.SIGINT)  # what Ctrl-C sends to the foreground group
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert err.strip().splitlines() == [
        "error: interrupted; every finished run is saved (continue with --resume)"
    ]
    assert 3 <= committed(out / "runs.sqlite") < 20
    p = _start_sweep(cfg, out, "--resume")
    assert p.wait(timeout=300) == 0, p.communicate()[1]
    p.communicate()
    for point in (0, 1):
        assert _db_rows(out / "runs.sqlite", point) == _db_rows(ref / "runs.sqlite", point)
