"""What a user sees of a drift mission (issue 35): the files, the viewer, the experiment's
drift section; each read back and checked against the mission's own numbers."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from helpers import cli
from scipy.stats import binomtest

from possearch.config.load import from_dict, load_config
from possearch.config.presets import preset_dict
from possearch.mission.batch import draw_truth, fly
from possearch.seeding import streams

ROOT = Path(__file__).resolve().parent.parent


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_run_writes_the_truth_and_the_objects(tmp_path):
    out = tmp_path / "run"
    r = cli("run", "--preset", "drift-piw", "--method", "bayes-drift", "--steps", "60",
            "--seed", "3", "--out", str(out), "--no-figures")  # fmt: skip
    assert r.returncode == 0, r.stderr
    sc = load_config("drift-piw")
    truth, _ = draw_truth(streams(3, 0, "bayes-drift").targets, sc, 60)
    t_rows = rows(out / "truth.csv")
    assert len(t_rows) == 61  # the start and every step, one object
    steps = rows(out / "steps.csv")
    for k in (0, 17, 60):
        row = t_rows[k]
        t = float(row["time_s"])
        assert t == (0.0 if k == 0 else float(steps[k - 1]["elapsed_s"]))
        np.testing.assert_allclose([float(row["x_m"]), float(row["y_m"])], truth.at(t)[0])
    for s in steps:
        assert s["objects_detected"] == s["targets_detected"]
        assert s["objects_located"] == s["true_positives"]
    summary = json.loads((out / "summary.json").read_text())
    d = summary["drift"]
    targets = rows(out / "targets.csv")
    first = float(targets[0]["detected_s"]) if targets[0]["detected_s"] != "nan" else None
    assert d["first_detection_s"] == [first]
    assert d["objects"] == 1 and d["particles"] == 5000 and d["source"] == "model (piw)"
    # the moving-object bound (SPEC §12.6) at the last step, above the path's POS
    assert summary["final"]["pos_bound"] >= summary["final"]["pos"]
    # the viewer's history holds the truth at every step
    h = np.load(out / "history.npz")
    assert h["truth"].shape == (61, 1, 2)
    np.testing.assert_allclose(h["truth"][60, 0], truth.at(float(steps[-1]["elapsed_s"]))[0])
    from possearch.report.viewer import payload

    assert len(payload(out)["truth"]) == 61


def test_the_regions_hold_their_mass_and_nest():
    d = preset_dict("drift-piw")
    d["search"]["max_steps"] = 10
    sc = from_dict(d)
    r = fly(sc, "bayes-drift", 0, 0)
    b = r.belief
    for t in (0.0, 3600.0, 7200.0):
        r50, r90 = b.region(t, 0.5), b.region(t, 0.9)
        assert set(r50.tolist()) <= set(r90.tolist())
        pos = b.positions(t)
        cells = b.grid.active_cell_of(pos[:, 0], pos[:, 1])
        m = np.bincount(cells[cells >= 0], weights=b.w[cells >= 0], minlength=b.grid.n_cells)
        total = m.sum()
        for level, reg in ((0.5, r50), (0.9, r90)):
            assert m[reg].sum() >= level * total * (1 - 1e-12)
            # minimal: without its lightest cell it holds less
            assert m[reg].sum() - m[reg].min() < level * total


def test_mission_geojson_has_the_hourly_regions(tmp_path):
    pytest.importorskip("netCDF4")
    out = tmp_path / "file"
    r = cli("run", "--config", str(ROOT / "examples" / "drift-piw-file.toml"), "--method",
            "bayes-drift", "--steps", "80", "--out", str(out), "--no-figures")  # fmt: skip
    assert r.returncode == 0, r.stderr
    gj = json.loads((out / "mission.geojson").read_text())
    regions = [f["properties"] for f in gj["features"] if f["properties"].get("kind") == "ensemble"]
    hours = sorted({p["hour"] for p in regions})
    assert hours[0] == 0.0 and len(hours) >= 2  # 80 steps are more than an hour
    for h in hours:
        levels = {p["level"]: p["cells"] for p in regions if p["hour"] == h}
        assert set(levels) == {0.5, 0.9} and levels[0.5] <= levels[0.9]
    t_rows = rows(out / "truth.csv")
    assert {"lon", "lat"} <= set(t_rows[0])
    lon, lat = float(t_rows[0]["lon"]), float(t_rows[0]["lat"])
    assert 3.0 < lon < 5.0 and 56.0 < lat < 57.0


def test_the_experiment_reports_the_fraction_detected(tmp_path):
    out = tmp_path / "exp"
    r = cli("experiment", "--preset", "drift-piw", "--set", "search.max_steps=40",
            "--set", "drift.particles=500", "--methods", "bayes-drift,bayes-static",
            "--runs", "6", "--workers", "2", "--out", str(out), "--no-figures")  # fmt: skip
    assert r.returncode == 0, r.stderr
    det = rows(out / "detected.csv")
    assert len(det) == 40
    assert not (out / "fig6_detected.png").exists()  # --no-figures
    report = (out / "report.md").read_text()
    assert "## Objects that drift" in report
    sc = from_dict({"preset": "drift-piw", "search": {"max_steps": 40},
                    "drift": {"particles": 500}})  # fmt: skip
    found = np.zeros(40)
    pos = np.zeros(40)
    for run in range(6):
        res = fly(sc, "bayes-drift", 0, run)
        k = int(res.detected_k[0])
        if k:
            found[k - 1 :] += 1
        pos += res.columns["pos"] / 6
    for j in (9, 39):
        got = float(det[j]["bayes-drift.detected"])
        assert got == pytest.approx(found[j] / 6, abs=1e-6)
        ci = binomtest(int(found[j]), 6).proportion_ci(0.95, method="exact")
        assert float(det[j]["bayes-drift.detected.lo"]) == pytest.approx(ci.low, abs=1e-6)
        assert float(det[j]["bayes-drift.detected.hi"]) == pytest.approx(ci.high, abs=1e-6)
        assert float(det[j]["bayes-drift.predicted"]) == pytest.approx(pos[j], abs=1e-6)


# -- a drift mission flies as a static one: live, the zones, endurance, flight plans ------------
def test_a_simulated_live_drift_mission_decides_as_run(tmp_path):
    """possearch simulate plays the drifting truth (sensed where it is at each scan's time)
    against a live mission: its decisions equal possearch run's with the same seed."""
    run = tmp_path / "run"
    live = tmp_path / "live"
    common = ["--preset", "drift-piw", "--method", "bayes-drift", "--steps", "40", "--seed",
              "2", "--no-figures"]  # fmt: skip
    assert cli("run", *common, "--out", str(run)).returncode == 0
    r = cli("simulate", *common, "--out", str(live))
    assert r.returncode == 0, r.stderr
    assert "no truth told" in r.stdout
    a, b = rows(run / "steps.csv"), rows(live / "steps.csv")
    assert len(a) == len(b) == 40
    for c in ("k", "time_s", "x_m", "y_m", "heading_rad", "turn_rate_rad_s", "n_reports"):
        assert [r_[c] for r_ in a] == [r_[c] for r_ in b], c


@pytest.mark.parametrize(
    "method",
    [
        "bayes-drift",
        "bayes-drift:lawnmower",
        "bayes-drift:expanding-square",
        "bayes-drift:lookahead-2",
    ],
)
def test_drift_missions_keep_out_of_a_zone_and_come_home_under_the_defaults(tmp_path, method):
    """A zone between the start and the datum, an endurance: under the default settings
    every written leg and every flown arc keeps out, and the drone comes home."""
    import shapely
    from test_safety import ORIGIN, dense_arcs, legs_inside, zone_file

    path, zones = zone_file(tmp_path, [(40_000, 12_000, 60_000, 20_000)])
    out = tmp_path / "run"
    sets = [*ORIGIN, f"area.no_fly_file='{path}'", "drone.endurance_s=12000"]
    steps = "40" if "lookahead" in method else "150"
    r = cli("run", "--preset", "drift-piw", *sum((["--set", s] for s in sets), []), "--method",
            method, "--steps", steps, "--out", str(out), "--quiet", "--no-figures")  # fmt: skip
    assert r.returncode == 0, r.stderr
    (plan,) = sorted(out.glob("mission*.waypoints"))
    assert legs_inside(plan, zones) == 0.0
    s = json.loads((out / "summary.json").read_text())
    assert not s["airspace_blocked"] and not s["endurance"]["endurance_exceeded"]
    sc = load_config("drift-piw", None, sets)
    res = fly(sc, method, 0, 0, steps=int(steps))
    box = shapely.box(40_000, 12_000, 60_000, 20_000)
    (arc,) = dense_arcs(res, sc)
    assert not shapely.LineString(arc).intersects(box)


def test_the_learning_environment_flies_a_drift_mission_as_run():
    gymnasium = pytest.importorskip("gymnasium")
    import possearch.rl  # noqa: F401 - registers the environment

    env = gymnasium.make("possearch/Search-v0", config="drift-piw", method="bayes-drift")
    env.reset(seed=3)
    for _ in range(30):
        env.step(env.unwrapped.planner_action())
    res = fly(load_config("drift-piw"), "bayes-drift", 3, 0, steps=30)
    flown = env.unwrapped.episode.mission.result()
    for c in ("x_m", "y_m", "n_reports", "targets_detected", "pos"):
        np.testing.assert_array_equal(flown.columns[c], res.columns[c], err_msg=c)


def test_a_drift_sweep_reports_the_objects_at_each_point(tmp_path):
    grid = tmp_path / "sweep.toml"
    grid.write_text('preset = "drift-piw"\nmethods = ["bayes-drift", "bayes-static"]\nruns = 4\n'
                    '[set]\n"search.max_steps" = 30\n"drift.particles" = 300\n'
                    '[axes]\n"drift.wind_ms" = [4.0, 12.0]\n')  # fmt: skip
    out = tmp_path / "sweep"
    r = cli("sweep", "--grid", str(grid), "--out", str(out), "--workers", "2", "--no-figures")
    assert r.returncode == 0, r.stderr
    report = (out / "report.md").read_text()
    section = report.split("## Objects that drift at each point")[1].split("\n## ")[0]
    lines = [x for x in section.splitlines() if x.startswith("| drift.wind_ms")]
    assert len(lines) == 2 and all(x.count("predicted") == 2 for x in lines)
    # the fraction at the 12 m/s point, by hand from the runs
    sc = from_dict({"preset": "drift-piw", "search": {"max_steps": 30},
                    "drift": {"particles": 300, "wind_ms": 12.0}})  # fmt: skip
    found = sum(bool(fly(sc, "bayes-drift", 0, run).detected_k[0]) for run in range(4))
    assert lines[1].split("|")[2].strip().lstrip("*").startswith(f"{found / 4:.2f} [")


def test_a_table_as_a_sweep_axis_reads_back_as_csv(tmp_path):
    """A whole [truth.drift] table per level (JSON with commas) is one quoted CSV field."""
    grid = tmp_path / "sweep.toml"
    grid.write_text('preset = "drift-piw"\nmethods = ["bayes-drift", "bayes-drift-mixture"]\n'
                    'runs = 2\n[set]\n"search.max_steps" = 20\n"drift.particles" = 100\n'
                    '"drift.current_lo_ms" = [0.2, 0.05]\n"drift.current_hi_ms" = [0.3, 0.15]\n'
                    '[axes]\n"truth.drift" = [{downwind_slope = 0.96},\n'
                    '  {downwind_slope = 0.96, wind_to_deg = 120.0}]\n')  # fmt: skip
    out = tmp_path / "sweep"
    r = cli("sweep", "--grid", str(grid), "--out", str(out), "--workers", "2", "--no-figures")
    assert r.returncode == 0, r.stderr
    table = rows(out / "sweep.csv")
    assert len(table) == 4
    assert json.loads(table[-1]["truth.drift"]) == {"downwind_slope": 0.96, "wind_to_deg": 120.0}
    assert table[-1]["method"] == "bayes-drift-mixture"
    assert "Minimax method" in (out / "report.md").read_text()


@pytest.mark.parametrize("args", [
    ["run", "--preset", "drift-piw", "--method", "possibilistic"],
    ["experiment", "--preset", "drift-piw", "--methods", "bayes-drift,bayes-true", "--runs", "2"],
    ["run", "--preset", "paper", "--method", "bayes-drift"],
    ["run", "--preset", "paper", "--method", "bayes-true:expanding-square"],
    ["run", "--preset", "drift-piw", "--set", "drift.current_lo_ms=[0.3, 0.0]",
     "--set", "drift.current_hi_ms=[0.2, 0.1]"],
])  # fmt: skip
def test_a_method_that_cannot_fly_the_drift_is_one_line_and_writes_nothing(tmp_path, args):
    out = tmp_path / "out"
    r = cli(*args, "--out", str(out))
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.startswith("error: ") and r.stderr.count("\n") == 1, r.stderr
    assert not out.exists()
