"""Several drones on one map (issue 14, SPEC §10.5)."""

from __future__ import annotations

import numpy as np
import pytest

from possearch.config.presets import preset_dict
from possearch.config.scenario import from_dict
from possearch.errors import ConfigError
from possearch.methods import _PLANNERS, make_belief, register_planner
from possearch.mission import fly, place_targets, run_mission
from possearch.planning.base import Plan, PlanView
from possearch.planning.greedy import GreedyPlanner
from possearch.records import STEP_COLUMNS
from possearch.seeding import streams
from possearch.world.build import world
from tests.conftest import small_dict
from tests.helpers import log_scans


class Spy:
    """Greedy, recording the information of the map each drone plans on."""

    def __init__(self) -> None:
        self.seen: list[tuple[int, float]] = []
        self.inner = GreedyPlanner()

    def plan(self, view: PlanView, rng: np.random.Generator) -> Plan:
        self.seen.append((view.drone, view.belief.information))
        return self.inner.plan(view, rng)


@pytest.mark.parametrize("coordination", ["sequential", "independent"])
def test_each_drone_plans_on_the_map_its_coordination_defines(monkeypatch, coordination):
    # sequential: drone i plans on the shared map after every scan before it in (step,
    # drone) order; independent: on the map of its own earlier scans only. Oracle: the
    # logged scans replayed on fresh maps.
    d = small_dict()
    d["drone"]["starts"] = [[5000.0, 1000.0, 90.0], [15000.0, 1000.0, 90.0]]
    d["fleet"] = {"coordination": coordination}
    sc = from_dict(d)
    log = log_scans(monkeypatch)
    spy = Spy()
    s = streams(4, 0, "possibilistic")
    res = run_mission(sc, "possibilistic", place_targets(s.targets, sc), s.sensing, steps=10,
                      planner=spy)  # fmt: skip
    shared = make_belief(sc, "possibilistic")
    own = [make_belief(sc, "possibilistic") for _ in range(2)]
    for j, (drone, info) in enumerate(spy.seen):
        want = shared.information if coordination == "sequential" else own[drone].information
        assert info == want, (j, drone)
        scan = log[j]
        shared.update_reports(scan.fov_cells, scan.fov_ranges, scan.report_cells)
        own[drone].update_reports(scan.fov_cells, scan.fov_ranges, scan.report_cells)
    np.testing.assert_array_equal(shared.state, res.belief.state)


def test_independent_far_apart_drones_are_two_single_missions_merged():
    # starts 80 km apart, 10 km sensor range, 8 steps of at most 3.6 km: the sensing areas
    # never meet, so each independent drone flies the single-drone mission of its own start
    # and stream, and the fleet map is the union of the two single maps
    d = preset_dict("paper")
    d["drone"]["starts"] = [[10_000.0, 45_000.0, 90.0], [90_000.0, 45_000.0, 90.0]]
    d["fleet"] = {"coordination": "independent"}
    d["targets"].update(placement="uniform")
    fleet_sc = from_dict(d)
    targets = place_targets(np.random.default_rng(1), fleet_sc)
    res = run_mission(fleet_sc, "bayes-true", targets,
                      [np.random.default_rng(10), np.random.default_rng(11)], steps=8)  # fmt: skip
    merged = make_belief(fleet_sc, "bayes-true").state.copy()
    seen = np.zeros(world(fleet_sc).grid.n_cells, dtype=bool)
    for i, seed in enumerate((10, 11)):
        d1 = preset_dict("paper")
        d1["drone"]["starts"] = [d["drone"]["starts"][i]]
        d1["targets"].update(placement="uniform")
        single = run_mission(from_dict(d1), "bayes-true", targets, np.random.default_rng(seed),
                             steps=8)  # fmt: skip
        rows = res.columns["drone"] == i
        for c in ("x_m", "y_m", "turn_rate_rad_s", "duration_s", "n_reports"):
            np.testing.assert_array_equal(res.columns[c][rows], single.columns[c], err_msg=c)
        changed = single.belief.state[0] != 0.5
        assert not (changed & seen).any()  # the two maps never touch
        merged[0, changed] = single.belief.state[0, changed]
        seen |= changed
    np.testing.assert_array_equal(res.belief.state, merged)


def test_min_separation_is_never_violated():
    d = small_dict()
    d["drone"]["count"] = 3
    d["fleet"] = {"min_separation_m": 3000.0}
    sc = from_dict(d)
    for method in ("possibilistic", "bayes-true"):
        res = fly(sc, method, seed=2, steps=30)
        c = res.columns
        x = c["x_m"].reshape(-1, 3)
        y = c["y_m"].reshape(-1, 3)
        evals = c["planner_evaluations"].reshape(-1, 3)
        before = np.concatenate([res.starts[None, :, :2], np.stack([x, y], -1)])
        checked = 0
        for k in range(x.shape[0]):
            for i in range(3):
                if evals[k, i] == 0:
                    continue  # the SPEC §5 fallback: nothing was admissible
                # the poses drone i saw: lower drones already moved this step
                others = [before[k + 1, j] if j < i else before[k, j] for j in range(3) if j != i]
                for o in others:
                    assert np.hypot(x[k, i] - o[0], y[k, i] - o[1]) >= 3000.0 - 1e-9
                    checked += 1
        assert checked > 100  # not vacuous: most steps had an admissible action


def test_formations_and_validation():
    d = small_dict()
    d["drone"].update(count=4, formation="spread")
    sc = from_dict(d)
    p = world(sc).start_poses()
    assert p.shape == (4, 3)
    g = world(sc).grid
    assert np.all(g.contains(p[:, 0], p[:, 1]))
    # every drone heads for the centre
    cx, cy = g.centre
    np.testing.assert_allclose(p[:, 2], np.arctan2(cy - p[:, 1], cx - p[:, 0]))
    np.testing.assert_allclose(p[0, :2], [10_000.0, 500.0])  # nearest the configured start
    d["drone"].update(formation="circle")
    with pytest.raises(ConfigError, match=r"drone\.formation: not an allowed value"):
        from_dict(d)
    d = small_dict()
    d["fleet"] = {"coordination": "greedy"}
    with pytest.raises(ConfigError, match=r"fleet\.coordination: not an allowed value"):
        from_dict(d)


def test_one_drone_fleet_options_change_nothing(small):
    d = small_dict()
    d["drone"]["starts"] = [[10_000.0, 0.0, 90.0]]
    d["fleet"] = {"coordination": "independent", "min_separation_m": 5000.0}
    a = fly(small, "bayes-mid", seed=6, steps=20)
    b = fly(from_dict(d), "bayes-mid", seed=6, steps=20)
    for c in STEP_COLUMNS:
        np.testing.assert_array_equal(a.columns[c], b.columns[c], err_msg=c)


def test_fleet_summary_and_elapsed_time(tmp_path):
    d = small_dict()
    d["drone"]["count"] = 2
    res = fly(from_dict(d), "bayes-true", seed=1, steps=5)
    t = res.columns["time_s"].reshape(-1, 2)
    np.testing.assert_array_equal(res.fleet("elapsed_s"), t.max(axis=1))
    register_planner("spy", lambda sc, name: Spy(), "test")
    try:
        assert fly(from_dict(d), "bayes-true:spy", seed=1, steps=2).n_steps == 2
    finally:
        del _PLANNERS["spy"]


def test_compare_and_time_axis_from_the_cli(tmp_path):
    from tests.helpers import cli, write_small

    cfg = write_small(tmp_path / "s.toml")
    dirs = []
    for n in (1, 2):
        out = tmp_path / f"d{n}"
        r = cli("experiment", "--config", str(cfg), "--methods", "bayes-true", "--runs", "3",
                "--steps", "6", "--set", f"drone.count={n}", "--out", str(out), "--quiet",
                "--no-figures", "--workers", "1")  # fmt: skip
        assert r.returncode == 0, r.stderr
        dirs.append(str(out))
    r = cli("report", dirs[1], "--time-axis")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "d2" / "fig3_ospa.png").stat().st_size > 0
    r = cli("compare", *dirs, "--labels", "one,two", "--out", str(tmp_path / "c"))
    assert r.returncode == 0, r.stderr
    csv_lines = (tmp_path / "c" / "compare.csv").read_text().splitlines()
    assert csv_lines[0].startswith('time_s,"one: bayes-true"')
    assert len(csv_lines) == 1 + 241
    # at time 0 nothing has been estimated: OSPA is the cut-off in both
    first = [float(v) for v in csv_lines[1].split(",")]
    assert first[1] == first[4] == 50_000.0
    md = (tmp_path / "c" / "compare.md").read_text()
    assert "| two: bayes-true | 2 drone(s), sequential, 3 runs |" in md
    assert (tmp_path / "c" / "compare_ospa_time.png").stat().st_size > 0


def test_time_grid_resampling_by_hand():
    from possearch.stats import on_time_grid

    times = np.array([[60.0, 180.0, 240.0], [120.0, 180.0, 300.0]])
    values = np.array([[5.0, 4.0, 3.0], [9.0, 8.0, 7.0]])
    grid = np.array([0.0, 60.0, 100.0, 180.0, 250.0, 300.0])
    got = on_time_grid(times, values, grid, 10.0)
    np.testing.assert_array_equal(got[0], [10, 5, 5, 4, 3, 3])
    np.testing.assert_array_equal(got[1], [10, 10, 10, 8, 8, 7])


def test_run_summary_has_per_drone_and_fleet_totals(tmp_path):
    import json

    from tests.helpers import cli, write_small

    cfg = write_small(tmp_path / "s.toml")
    out = tmp_path / "r"
    r = cli("run", "--config", str(cfg), "--set", "drone.count=3", "--steps", "5", "--out",
            str(out), "--no-figures", "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert [d["drone"] for d in s["per_drone"]] == [0, 1, 2]
    assert s["fleet"]["reports"] == sum(d["reports"] for d in s["per_drone"])
    assert s["fleet"]["elapsed_s"] == max(d["flight_time_s"] for d in s["per_drone"])
    assert len(s["starts"]) == 3
