"""The 0.2 core (issue 9): methods as belief and planner, masks, priors, fleets, overrides,
the 0.1 regression, and the import graph."""

from __future__ import annotations

import ast
import json
import math
from pathlib import Path

import numpy as np
import pytest

from possearch.belief.bayes import binary_entropy, expected_entropy
from possearch.config.scenario import from_dict, load_config
from possearch.errors import ConfigError
from possearch.experiment.runner import run_experiment
from possearch.methods import (
    _BELIEFS,
    _PLANNERS,
    make_belief,
    parse_method,
    register_belief,
    register_planner,
)
from possearch.mission import fly, place_targets, run_mission, start_poses
from possearch.planning.base import Plan, PlanView
from possearch.records import STEP_COLUMNS
from possearch.reference.beliefs import full_information
from possearch.reference.geometry import naive_disk
from possearch.reference.sensor import scan_in_area
from possearch.seeding import streams
from possearch.world.build import world
from possearch.world.grid import Grid
from possearch.world.sensor import SensorKnowledge as Know
from possearch.world.sensor import Simulator
from tests.conftest import small_dict
from tests.helpers import log_scans

ROOT = Path(__file__).resolve().parent.parent
V01 = json.loads((ROOT / "tests" / "data" / "v01_small.json").read_text())
V01_COLUMNS = ("k", "time_s", "x_m", "y_m", "heading_rad", "turn_rate_rad_s", "duration_s",
               "n_reports", "n_estimates", "true_positives", "false_positives",
               "targets_detected", "information", "ospa_m", "impossible")  # fmt: skip


# -- methods ------------------------------------------------------------------------------------
def test_method_names_are_belief_and_planner():
    assert parse_method("bayes-true").name == "bayes-true"
    assert parse_method("bayes-true:greedy").name == "bayes-true"
    assert parse_method("possibilistic:greedy").planner == "greedy"
    with pytest.raises(ConfigError, match=r"--method: unknown planner; did you mean 'greedy'"):
        parse_method("bayes-true:greedyy")
    with pytest.raises(ConfigError, match=r"--method: unknown belief model; did you mean"):
        parse_method("bayes-tru")
    with pytest.raises(ConfigError, match=r"empty planner"):
        parse_method("bayes-true:")


def test_greedy_suffix_is_the_same_method_bit_for_bit(small):
    a = fly(small, "possibilistic", seed=3, steps=15)
    b = fly(small, "possibilistic:greedy", seed=3, steps=15)
    for c in STEP_COLUMNS:
        np.testing.assert_array_equal(a.columns[c], b.columns[c], err_msg=c)


@pytest.mark.parametrize("key", sorted(V01["missions"]))
def test_one_drone_rectangle_uniform_prior_greedy_is_0_1(key):
    # oracle: missions flown by possearch 0.1 (tests/data/v01_small.json says how). The new
    # tie rule can in principle change a step; on these 10 missions it changes none.
    method, seed = key.split("/")
    d = small_dict()
    d["drone"].update(start_jitter_m=300.0, start_jitter_deg=5.0, start_y_m=2000.0)
    res = fly(from_dict(d), method, int(seed), run=3, steps=40, stop_epsilon=0.0)
    want = V01["missions"][key]
    for c in V01_COLUMNS:
        np.testing.assert_array_equal(res.columns[c], np.asarray(want[c]), err_msg=c)
    assert np.all(res.columns["drone"] == 0)


class StraightPlanner:
    """A planner defined outside the package: fly straight while it can."""

    def plan(self, view: PlanView, rng: np.random.Generator) -> Plan:
        ex, ey, _ = view.actions.end_poses(view.x, view.y, view.theta, view.speed)
        ok = view.grid.contains(ex, ey) & (view.actions.omega == 0.0)
        return Plan(int(np.argmax(ok)) if ok.any() else 0, 1)


def test_belief_and_planner_registered_from_outside_run_in_an_experiment(tmp_path):
    from possearch.belief import BayesMap

    def optimist(sc, name):
        s = sc.sensor
        return BayesMap(
            world(sc).grid, Know(None, s.false_alarm, max_range_m=s.max_range_m), world(sc).band.hi
        )

    register_belief("bayes-optimist", optimist, "Bayes with the upper curve (test)")
    register_planner("straight", lambda sc, name: StraightPlanner(), "never turn (test)")
    try:
        sc = from_dict(small_dict())
        out = run_experiment(
            sc, tmp_path / "e", ["bayes-optimist:straight", "bayes-true"], runs=2, steps=6,
            workers=2,
        )  # fmt: skip
        assert out.computed == 4 and not out.failures
        res = fly(sc, "bayes-optimist:straight", seed=0, steps=6)
        assert np.all(res.columns["turn_rate_rad_s"] == 0.0)
        # the external belief is the built-in bayes-hi model: the same threat map
        ref = make_belief(sc, "bayes-hi")
        assert type(res.belief) is type(ref)
    finally:
        del _BELIEFS["bayes-optimist"], _PLANNERS["straight"]


# -- masks and priors ------------------------------------------------------------------------------
def _l_shape() -> np.ndarray:
    # 20 x 18 cells; the north-east 10 x 9 block is inactive: an L
    m = np.ones((18, 20), dtype=bool)
    m[9:, 10:] = False
    return m


def _masked(tmp_path: Path, **over) -> object:
    np.save(tmp_path / "mask.npy", _l_shape())
    d = small_dict()
    d["area"]["mask_file"] = str(tmp_path / "mask.npy")
    d["targets"].update(placement="uniform", count=30)
    for k, v in over.items():
        d[k].update(v)
    return from_dict(d)


def test_l_shaped_mask_no_target_report_or_estimate_on_a_masked_cell(tmp_path):
    sc = _masked(tmp_path)
    g = world(sc).grid
    assert g.n_active == 20 * 18 - 10 * 9
    inactive = ~g.active
    for seed in range(5):
        t = place_targets(np.random.default_rng(seed), sc)
        assert not inactive[g.cell_of(t[:, 0], t[:, 1])].any()
    sim = Simulator(g, world(sc).truth)
    rng = np.random.default_rng(0)
    t = place_targets(rng, sc)
    for x, y in ((15_000.0, 14_000.0), (10_000.0, 9_000.0), (5_000.0, 5_000.0)):
        s = sim.scan(rng, x, y, t)
        assert not inactive[s.fov_cells].any() and not inactive[s.report_cells].any()
        ref_cells, ref_ranges = naive_disk(g, x, y, sc.sensor.max_range_m)
        np.testing.assert_array_equal(s.fov_cells, ref_cells)
    for method in ("possibilistic", "bayes-true"):
        res = fly(sc, method, seed=1, steps=40)
        b = res.belief
        assert not b.estimate_mask[inactive].any()
        np.testing.assert_array_equal(b.state[:, inactive], 1.0 if b.state.shape[0] == 2 else 0.5)
        # H and G average over the active cells only
        assert b.information == pytest.approx(full_information(b), abs=1e-12)


def test_information_averages_over_active_cells_by_hand():
    # 2 x 2 grid, cell 3 inactive; P = (0.5, 0.25, 0.9) on the active cells:
    # H = (h(.5) + h(.25) + h(.9)) / 3 = (1 + 0.811278 + 0.468996) / 3 = 0.760091 bits
    from possearch.belief import BayesMap, PossibilisticMap
    from possearch.world.sensor import Band, GaussianCurve

    g = Grid(2, 2, 1000.0, np.array([[True, True], [True, False]]))
    lo = np.array([0.5, 0.25, 0.9, 0.0])
    b = BayesMap(g, Know(None, 0.01), GaussianCurve(1000.0, 300.0), prior=(lo, lo))
    assert b.information == pytest.approx(0.7600914, abs=1e-6)
    assert b.n_active == 3
    # possibilistic, prior [0, 1] on active cells: G = 1; prior [0.2, 0.6] on cell 0:
    # Pi1 = 0.6/0.8 = 0.75, Pi0 = 1, so G = (1 - 0.25 + 1 + 1) / 3
    plo, phi = np.array([0.2, 0.0, 0.0, 0.0]), np.array([0.6, 1.0, 1.0, 1.0])
    band = Band.from_pair(GaussianCurve(1000.0, 300.0), GaussianCurve(2000.0, 500.0))
    p = PossibilisticMap(g, Know(band, 0.01, 0.01), prior=(plo, phi))
    np.testing.assert_allclose(p.state[:, 0], [0.75, 1.0])
    assert p.information == pytest.approx((0.75 + 1 + 1) / 3, abs=1e-15)


def test_non_uniform_prior_first_greedy_action_by_hand(tmp_path):
    # a precise prior: P = 0 (known empty) everywhere except an ignorance strip (P = 0.5)
    # along the east edge. Only strip cells can gain, so the first action is the one whose
    # end pose sees the most strip cells, weighted by range: computed here with the NumPy
    # formulas (eq. 4) over every cell, not by the planner.
    d = small_dict()
    d["drone"].update(start_x_m=11_000.0, start_y_m=1_000.0)
    sc0 = from_dict(d)
    g = world(sc0).grid
    prior = np.zeros((g.ny, g.nx))
    prior[:, 13:] = 0.5
    np.save(tmp_path / "prior.npy", prior)
    d["prior"] = {"file": str(tmp_path / "prior.npy")}
    sc = from_dict(d)
    res = fly(sc, "bayes-true", seed=0, steps=1)
    acts = world(sc).actions
    ex, ey, _ = acts.end_poses(11_000.0, 1_000.0, math.pi / 2, sc.drone.speed_mps)
    p = prior.reshape(-1)
    c = g.centres
    rewards = []
    for x, y in zip(ex, ey, strict=True):
        r = np.hypot(c[:, 0] - x, c[:, 1] - y)
        seen = r <= sc.sensor.max_range_m
        dd = world(sc).true_curve(r[seen])
        dd = dd + 0.005 * (1 - dd)
        gain = binary_entropy(p[seen]) - expected_entropy(p[seen], dd, 0.005)
        rewards.append(gain.sum() / g.n_cells if g.contains(x, y) else -np.inf)
    rewards = np.array(rewards)
    best = int(np.argmax(rewards))
    second = np.sort(rewards)[-2]
    assert rewards[best] > second * (1 + 1e-6) > 0  # a clear winner, no tie to resolve
    assert acts.omega[best] < 0  # a right turn, towards the strip
    assert res.columns["turn_rate_rad_s"][0] == acts.omega[best]
    assert res.columns["duration_s"][0] == acts.duration[best]


def test_bad_masks_and_priors_are_refused_in_one_line(tmp_path):
    np.save(tmp_path / "wrong.npy", np.ones((3, 3), dtype=bool))
    np.save(tmp_path / "none.npy", np.zeros((18, 20), dtype=bool))
    np.save(tmp_path / "p.npy", np.full((18, 20), 1.5))
    np.save(tmp_path / "p2.npy", np.stack([np.full((18, 20), 0.6), np.full((18, 20), 0.4)]))
    (tmp_path / "junk.npy").write_bytes(b"not an array")
    cases = [
        ({"area": {"mask_file": str(tmp_path / "wrong.npy")}}, r"area\.mask_file: shape \(3, 3\)"),
        ({"area": {"mask_file": str(tmp_path / "none.npy")}}, r"area\.mask_file: no active cell"),
        ({"area": {"mask_file": str(tmp_path / "nope.npy")}}, r"area\.mask_file: file not found"),
        ({"area": {"mask_file": str(tmp_path / "junk.npy")}}, r"area\.mask_file: not a readable"),
        ({"prior": {"file": str(tmp_path / "p.npy")}}, r"prior\.file: probability outside"),
        ({"prior": {"file": str(tmp_path / "p2.npy")}}, r"prior\.file: lower prior above"),
        ({"prior": {"lo": 0.5, "hi": 0.2}}, r"prior\.lo: above prior\.hi"),
        ({"prior": {"hi": 1.2}}, r"prior\.hi: probability outside \[0, 1\]"),
    ]
    for over, match in cases:
        d = small_dict()
        for k, v in over.items():
            d.setdefault(k, {}).update(v)
        with pytest.raises(ConfigError, match=match):
            from_dict(d)
    # targets must fit the active cells of their region
    np.save(tmp_path / "m.npy", _l_shape())
    d = small_dict()
    d["area"]["mask_file"] = str(tmp_path / "m.npy")
    d["targets"].update(count=60, corner_m=5000.0)  # the NW 5 km corner is masked out
    with pytest.raises(ConfigError, match=r"targets\.count: too many targets for the active"):
        from_dict(d)


# -- fleets ---------------------------------------------------------------------------------
def test_two_drone_mission_equals_its_scans_applied_in_drone_order(monkeypatch):
    # sequential greedy: every scan updates the shared map before the next drone plans;
    # replaying the logged scans on a fresh map, in (step, drone) order, gives the same map
    # bit for bit (so two drones whose scans coincide act as one drone scanning twice)
    d = small_dict()
    d["drone"]["starts"] = [[6000.0, 1000.0, 90.0], [14000.0, 1000.0, 90.0]]
    sc = from_dict(d)
    log = log_scans(monkeypatch)
    res = fly(sc, "possibilistic", seed=2, steps=12)
    assert len(log) == 24 and res.n_drones == 2
    replay = make_belief(sc, "possibilistic")
    for s in log:
        replay.update_reports(s.fov_cells, s.fov_ranges, s.report_cells)
    np.testing.assert_array_equal(replay.state, res.belief.state)
    # the same scan twice is the same as two coinciding drones: apply a scan twice
    one = make_belief(sc, "possibilistic")
    s = log[0]
    for _ in range(2):
        one.update_reports(s.fov_cells, s.fov_ranges, s.report_cells)
    two = make_belief(sc, "possibilistic")
    two.update_reports(s.fov_cells, s.fov_ranges, s.report_cells)
    two.update_reports(s.fov_cells, s.fov_ranges, s.report_cells)
    np.testing.assert_array_equal(one.state, two.state)
    # rows: one per drone per step, fleet columns equal within a step
    assert res.columns["drone"].tolist() == [0, 1] * 12
    for c in ("n_estimates", "ospa_m", "information", "targets_detected"):
        np.testing.assert_array_equal(res.columns[c][0::2], res.columns[c][1::2])


def test_line_formation_spreads_along_the_nearest_edge():
    d = small_dict()
    d["drone"]["count"] = 4
    sc = from_dict(d)
    p = start_poses(sc)
    np.testing.assert_allclose(p[:, 0], [2500.0, 7500.0, 12500.0, 17500.0])
    np.testing.assert_allclose(p[:, 1], 0.0)
    np.testing.assert_allclose(p[:, 2], math.pi / 2)
    d["drone"]["count"] = 1
    np.testing.assert_allclose(start_poses(from_dict(d))[0], [10_000.0, 0.0, math.pi / 2])


def test_fleet_start_poses_are_validated():
    for starts, match in (
        ([[1000.0, 1000.0, 90.0], [1000.0, 1000.0, 0.0]], r"two drones start at the same"),
        ([[1000.0, 99_000.0, 90.0]], r"drone\.starts\[0\]: start outside the area"),
        ([[1000.0, 1000.0]], r"drone\.starts\[0\]: not a pose"),
    ):
        d = small_dict()
        d["drone"]["starts"] = starts
        with pytest.raises(ConfigError, match=match):
            from_dict(d)


# -- overrides ------------------------------------------------------------------------------
def test_set_overrides_are_validated_like_a_file_and_kind_replaces_the_table():
    sc = load_config("paper", sets=["sensor.false_alarm=0.001", "drone.count=2"])
    assert sc.sensor.false_alarm == 0.001 and sc.drone.count == 2
    tables = []
    for key, mid in (("pd_a", 0.3), ("pd_b", 0.8), ("pd_true", 0.5)):
        tables += [
            f'sensor.{key}.kind="table"',
            f"sensor.{key}.range_m=[0, 5000, 10000]",
            f"sensor.{key}.pd=[1.0, {mid}, 0.0]",
        ]
    sc = load_config("paper", sets=tables)
    assert sc.sensor.pd_true.kind == "table" and sc.sensor.pd_true.mu_m is None
    assert sc.sensor.pd_true.pd == (1.0, 0.5, 0.0)
    with pytest.raises(ConfigError, match=r"sensor\.false_alarm: probability outside"):
        load_config("paper", sets=["sensor.false_alarm=2"])
    with pytest.raises(ConfigError, match=r"sensor\.false_alarms: unknown key; did you mean"):
        load_config("paper", sets=["sensor.false_alarms=0.1"])
    with pytest.raises(ConfigError, match=r"--set: not KEY=VALUE"):
        load_config("paper", sets=["sensor.false_alarm"])
    assert load_config("paper", sets=["drone.formation=line"]).drone.formation == "line"


def test_a_0_1_database_is_refused_on_resume_in_one_line(tmp_path):
    import sqlite3

    from possearch.errors import ExperimentError

    out = tmp_path / "old"
    out.mkdir()
    conn = sqlite3.connect(out / "runs.sqlite")
    conn.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
    conn.execute("INSERT INTO meta VALUES ('schema', '1')")
    conn.commit()
    conn.close()
    sc = from_dict(small_dict())
    with pytest.raises(ExperimentError, match=r"made by possearch 0\.1.*schema 4"):
        run_experiment(sc, out, ["bayes-true"], runs=1, steps=2, resume=True)


# -- the import graph -----------------------------------------------------------------------------
def _imports(path: Path, module: str) -> set[str]:
    """Every possearch module this file imports, anywhere in it (functions included)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("possearch")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.startswith("possearch"):
                out.add(node.module)
                out |= {f"{node.module}.{a.name}" for a in node.names}
    return out


def test_the_package_has_no_import_cycle():
    src = ROOT / "src"
    files = {
        ".".join(p.relative_to(src).with_suffix("").parts).removesuffix(".__init__"): p
        for p in (src / "possearch").rglob("*.py")
    }
    graph = {}
    for mod, path in files.items():
        # explicit imports only ("from possearch import x" is an edge to the package root;
        # the implicit run of a parent __init__ on "import a.b" is not a cycle)
        graph[mod] = {d for d in _imports(path, mod) if d in files and d != mod}
    state: dict[str, int] = {}

    def visit(node: str, trail: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycle = trail[trail.index(nxt) :] + [nxt] if nxt in trail else [node, nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt, [*trail, nxt])
        state[node] = 2

    for mod in sorted(graph):
        if mod not in state:
            visit(mod, [mod])
    assert len(graph) > 25  # the walk saw the whole package


def test_simulator_matches_its_numpy_reference(small):
    g, truth = world(small).grid, world(small).truth
    sim = Simulator(g, truth)
    t = place_targets(np.random.default_rng(4), small)
    for seed, (x, y) in enumerate(((3000.0, 3000.0), (10_000.0, 9_000.0), (19_500.0, 500.0))):
        a = sim.scan(np.random.default_rng(seed), x, y, t)
        cells, ranges = g.disk(x, y, truth.max_range_m)
        b = scan_in_area(np.random.default_rng(seed), g, x, y, t, truth, cells, ranges)
        np.testing.assert_array_equal(a.fov_cells, b.fov_cells)
        np.testing.assert_allclose(a.fov_ranges, b.fov_ranges, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(a.report_cells, b.report_cells)
        np.testing.assert_array_equal(a.detected, b.detected)


def test_a_scans_report_cells_are_numpys_unique_of_every_report():
    """The compiled scan sorts its reports itself: the detections' cells (any order,
    repeats) heap-sorted, then merged with the false alarms' (sorted, distinct) without
    repeats; against ``np.unique`` on random parts, empty parts, every value repeated, and
    orders that are a heapsort's worst and best cases."""
    from possearch.world._scan import heap_sort, merge_sorted

    rng = np.random.default_rng(7)
    cases = [(np.zeros(0, np.int64), np.zeros(0, np.int64)),
             (np.array([5, 5, 5]), np.zeros(0, np.int64)),
             (np.zeros(0, np.int64), np.array([1, 2, 9])),
             (np.arange(40)[::-1], np.arange(0, 80, 2)),
             (np.arange(40), np.arange(1, 80, 2)),
             (np.full(7, 3), np.array([3]))]  # fmt: skip
    for _ in range(300):
        det = rng.integers(0, 60, rng.integers(0, 30))
        fa = np.unique(rng.integers(0, 60, rng.integers(0, 30)))
        cases.append((det, fa))
    for det, fa in cases:
        cells = np.concatenate([det, fa]).astype(np.int64)
        want = np.unique(cells)
        got = merge_sorted(cells.copy(), det.size)
        assert got.dtype == np.int64
        np.testing.assert_array_equal(got, want)
        a = det.astype(np.int64)
        heap_sort(a)
        np.testing.assert_array_equal(a, np.sort(det))


def test_a_scan_with_many_false_alarms_and_detections_matches_the_reference(small):
    """Detections and false alarms in the same cells (F = 0.4, 400 targets): the sorted
    distinct report cells of the compiled scan equal the NumPy reference's."""
    from possearch.config.scenario import from_dict

    d = small_dict()
    d["sensor"]["false_alarm"] = 0.4
    sc = from_dict(d)
    g, truth = world(sc).grid, world(sc).truth
    sim = Simulator(g, truth)
    t = np.random.default_rng(3).uniform(0.0, g.width_m, (400, 2))
    for seed in range(5):
        a = sim.scan(np.random.default_rng(seed), 4000.0, 5000.0, t)
        cells, ranges = g.disk(4000.0, 5000.0, truth.max_range_m)
        b = scan_in_area(np.random.default_rng(seed), g, 4000.0, 5000.0, t, truth, cells, ranges)
        assert a.detected.sum() > 3 and a.report_cells.size > 10
        np.testing.assert_array_equal(a.report_cells, b.report_cells)


def test_planner_stream_is_its_own():
    a = streams(1, 0, "bayes-true")
    assert not np.array_equal(a.planner.random(3), a.sensing.random(3))
    targets = place_targets(a.targets, from_dict(small_dict()))
    assert targets.shape == (8, 2)
    res = run_mission(from_dict(small_dict()), "bayes-true", targets, a.sensing, steps=2)
    assert res.n_steps == 2


def test_the_house_no_module_over_700_lines_no_cli_function_over_80():
    """Issue 38's house rules: every module under 700 lines, and the command line thin (no
    function of ``possearch.cli`` over 80 lines)."""
    src = ROOT / "src" / "possearch"
    big = {str(p.relative_to(src)): n for p in src.rglob("*.py")
           if (n := len(p.read_text(encoding="utf-8").splitlines())) > 700}  # fmt: skip
    assert not big, big
    long = {}
    for p in (src / "cli").glob("*.py"):
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef) and node.end_lineno - node.lineno + 1 >= 80:
                long[f"{p.name}:{node.name}"] = node.end_lineno - node.lineno + 1
    assert not long, long


def test_the_reports_and_the_outputs_do_not_import_each_other_both_ways():
    """``outputs/`` (the mission's files) may use ``report/`` (its figures and the viewer's
    history); ``report/`` reaches the writers' registry through the leaf
    :mod:`possearch.writers`, never ``possearch.outputs``."""
    src = ROOT / "src"
    for p in (src / "possearch" / "report").rglob("*.py"):
        mod = ".".join(p.relative_to(src).with_suffix("").parts)
        bad = {d for d in _imports(p, mod) if d.startswith("possearch.outputs")}
        assert not bad, (mod, bad)


#: possearch's layers, bottom first (docs/architecture.md): a package imports only from its
#: own layer or those below (sideways or down; the cycle test above forbids circles)
LAYERS = [
    {"errors", "version", "records", "seeding", "stats", "provenance", "_jit", "_lazy",
     "_process", "_splitmix"},
    {"files", "possearch"},  # the package's root: its names are loaded on first use
    {"geo", "metrics", "assignment", "writers"},
    {"world"},
    {"config", "belief", "accounting"},
    {"accounting_drift", "planning"},
    {"methods", "reference"},
    {"mission"},
    {"experiment", "rl"},
    {"report"},
    {"outputs"},
    {"live"},
    {"cli", "testing"},
    {"__main__"},
]  # fmt: skip


def test_no_arrow_points_back_up_the_layers():
    src = ROOT / "src"
    rank = {name: i for i, layer in enumerate(LAYERS) for name in layer}

    def package(mod: str) -> str:
        parts = mod.split(".")
        return "possearch" if len(parts) == 1 else parts[1]

    seen = set()
    for p in (src / "possearch").rglob("*.py"):
        mod = ".".join(p.relative_to(src).with_suffix("").parts).removesuffix(".__init__")
        a = package(mod)
        seen.add(a)
        assert a in rank, f"{a}: not in LAYERS (place it)"
        for dep in _imports(p, mod):
            b = package(dep)
            if b != a and b in rank:
                assert rank[b] <= rank[a], f"{mod} imports {dep}: {b} is above {a}"
    assert len(seen) > 20
