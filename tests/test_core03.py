"""The 0.3 core (issue 20): beliefs' public face, the stepper, predict, outputs as a library,
the scenario in parts, oracles apart, and numba's cache across kernel files."""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from possearch.belief import bayes as bayes_fns
from possearch.belief.base import GridBelief, Params
from possearch.config.scenario import from_dict
from possearch.experiment.runner import run_experiment
from possearch.methods import _BELIEFS, register_belief
from possearch.mission import Mission, fly, place_targets, run_mission, start_poses
from possearch.outputs import (
    MissionRecorder,
    fly_and_write,
    register_writer,
    unregister_writer,
    write_mission,
)
from possearch.records import STEP_COLUMNS
from possearch.seeding import drone_sensing, streams
from possearch.world.build import world
from possearch.world.sensor import Simulator
from tests.conftest import small_dict

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "src" / "possearch"


# -- a belief registered from outside, in NumPy only ------------------------------------------
class NumpyThreatMap(GridBelief):
    """Bayes' threat map with the one-outcome reward (SPEC §3 option), written here from the
    public NumPy functions alone: no kernels, no parameter record. Its greedy choices must
    equal those of the built-in compiled ``bayes-true`` with ``search.bayes_reward =
    "single"`` (same equations, another implementation)."""

    variables = ("P",)

    def __init__(self, grid, pd, fa, tau, zeta, max_range_m) -> None:
        self.pd, self.fa = pd, fa
        super().__init__(grid, np.full((1, grid.n_cells), 0.5), tau, zeta, max_range_m)

    def params(self, ranges) -> Params:
        return (1.0 - (1.0 - self.pd(ranges)) * (1.0 - self.fa),)  # SPEC §2.4, combined

    def posterior(self, state, report, params):
        p, imp = bayes_fns.bayes_posterior(state[0], report, params[0], self.fa)
        return p[None, :], imp

    def uncertainty(self, state):
        return bayes_fns.binary_entropy(state[0])

    def presence(self, state):
        return state[0]

    def expected_uncertainty(self, state, params):
        new, _ = self.posterior(state, self.hypothesis(state), params)
        return self.uncertainty(new)


def _numpy_map(sc, name):
    w = world(sc)
    return NumpyThreatMap(w.grid, w.true_curve, sc.sensor.false_alarm, sc.search.tau,
                          sc.search.zeta, sc.sensor.max_range_m)  # fmt: skip


@pytest.fixture
def numpy_belief():
    register_belief("numpy-threat", _numpy_map, "a NumPy-only belief (test)")
    try:
        yield "numpy-threat"
    finally:
        del _BELIEFS["numpy-threat"]


def _single(d: dict | None = None):
    d = d or small_dict()
    d["search"]["bayes_reward"] = "single"
    return from_dict(d)


def test_a_numpy_only_belief_declares_no_kernels(numpy_belief):
    sc = _single()
    b = _numpy_map(sc, numpy_belief)
    caps = b.capabilities()
    assert not caps.compiled and caps.reward == "hypothesis" and not caps.submodular
    assert b.compiled() is None
    # the NumPy defaults of the public face equal the compiled Bayes map on the same state
    from possearch.methods import make_belief

    ref = make_belief(sc, "bayes-true")
    assert ref.capabilities().compiled and ref.capabilities().reward == "hypothesis"
    ex = np.array([5000.0, 9000.0, 15000.0])
    ey = np.array([4000.0, 9000.0, 2000.0])
    adm = np.array([True, True, False])
    np.testing.assert_allclose(b.rewards_at(ex, ey, adm), ref.rewards_at(ex, ey, adm),
                               rtol=1e-12, atol=1e-15)  # fmt: skip


@pytest.mark.parametrize("planner", ["greedy", "lookahead-2", "lawnmower"])
def test_numpy_belief_flies_like_the_compiled_map(numpy_belief, planner):
    # oracle: the compiled bayes-true with the one-outcome reward, same streams (the streams
    # are keyed by the method name, so the targets and the sensing are given explicitly)
    sc = _single()
    s = streams(3, 0, "bayes-true")
    targets = place_targets(s.targets, sc)
    starts = start_poses(sc, s.jitter)
    a = run_mission(sc, f"bayes-true:{planner}", targets, streams(3, 0, "x").sensing,
                    starts=starts, steps=12, stop_epsilon=0.0)  # fmt: skip
    b = run_mission(sc, f"{numpy_belief}:{planner}", targets, streams(3, 0, "x").sensing,
                    starts=starts, steps=12, stop_epsilon=0.0)  # fmt: skip
    for c in ("x_m", "y_m", "turn_rate_rad_s", "duration_s", "n_estimates", "true_positives"):
        np.testing.assert_array_equal(a.columns[c], b.columns[c], err_msg=c)
    np.testing.assert_allclose(a.columns["information"], b.columns["information"], rtol=1e-12)


def test_numpy_belief_with_mcts_is_seeded_and_stays_inside(numpy_belief):
    d = small_dict()
    d["planner"] = {"iterations": 60, "depth": 2}
    sc = _single(d)
    a = fly(sc, f"{numpy_belief}:mcts", seed=1, steps=6)
    b = fly(sc, f"{numpy_belief}:mcts", seed=1, steps=6)
    for c in STEP_COLUMNS:
        np.testing.assert_array_equal(a.columns[c], b.columns[c], err_msg=c)
    g = world(sc).grid
    assert np.all(g.contains(a.columns["x_m"], a.columns["y_m"]))
    assert np.all(a.columns["planner_evaluations"] > 60)  # every iteration scored scans


def test_numpy_belief_in_a_two_worker_experiment(numpy_belief, tmp_path):
    d = small_dict()
    d["planner"] = {"iterations": 30, "depth": 2}
    sc = _single(d)
    methods = [numpy_belief] + [f"{numpy_belief}:{p}" for p in ("lookahead-2", "mcts", "lawnmower")]
    out = run_experiment(sc, tmp_path / "e", methods, runs=2, steps=4, workers=2)
    assert out.computed == 8 and not out.failures
    # a worker's mission equals the same mission flown here
    from possearch.report.tables import load

    data = load(tmp_path / "e")
    try:
        for m in methods:
            here = fly(sc, m, seed=0, run=1, steps=4)
            np.testing.assert_array_equal(data.store.positions(m, 1)[0], here.path[1:], err_msg=m)
    finally:
        data.store.close()


# -- what planning/ may know ----------------------------------------------------------------
def _planning_files():
    return sorted((SRC / "planning").glob("*.py"))


def test_planners_use_only_the_public_face_of_beliefs():
    concrete = {"BayesMap", "PossibilisticMap", "ProfileMap", "SharedMap", "BayesForm",
                "PossForm", "ProfileForm"}  # fmt: skip
    for path in _planning_files():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module:
                assert node.module != "possearch.belief._kernels", path.name
                names = {a.name for a in node.names}
                assert not names & concrete, (path.name, names & concrete)
                assert not node.module.startswith("possearch.belief.") or node.module in (
                    "possearch.belief.base",
                    "possearch.belief.compiled",
                ), (path.name, node.module)
            if isinstance(node, ast.Call) and getattr(node.func, "id", "") in (
                "isinstance",
                "getattr",
                "hasattr",
            ):
                text = ast.unparse(node)
                assert not any(c in text for c in concrete), (path.name, text)
                assert "reward" not in text, (path.name, text)
            if isinstance(node, ast.Attribute) and node.attr in ("state", "form", "_form"):
                assert ast.unparse(node.value) not in ("b", "belief", "view.belief"), (
                    path.name,
                    ast.unparse(node),
                )


def test_production_code_imports_no_oracle():
    for path in SRC.rglob("*.py"):
        if "reference" in path.relative_to(SRC).parts:
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module:
                assert not node.module.startswith("possearch.reference"), path
            if isinstance(node, ast.Import):
                assert not any(a.name.startswith("possearch.reference") for a in node.names)


def test_the_config_is_schema_only():
    # the schema module builds no world object and reads no file
    text = (SRC / "config" / "schema.py").read_text(encoding="utf-8")
    tree = ast.parse(text)
    mods = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert mods <= {"__future__", "dataclasses", "typing", "possearch.world.sensor"}, mods
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef) and node.name == "Scenario":
            methods = {f.name for f in node.body if isinstance(f, ast.FunctionDef)}
            assert not methods & {"grid", "truth", "start_poses", "geo", "prior_interval"}


# -- the stepper --------------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["possibilistic", "bayes-mid", "possibilistic-shared"])
def test_a_mission_stepped_from_outside_equals_run_mission(small, method):
    res = fly(small, method, seed=5, run=2, steps=25)
    s = streams(5, 2, method)
    targets = place_targets(s.targets, small)
    starts = start_poses(small, s.jitter)
    sim = Simulator(world(small).grid, world(small).truth)
    m = Mission(small, method, targets, starts, steps=25, planner_rng=s.planner,
                stop_epsilon=0.0)  # fmt: skip
    taken = []
    while not m.done:
        m.begin_step()
        plan = m.plan(0)  # this test is the driver: one action at a time
        taken.append(plan.action)
        scans = [sim.scan(s.sensing, x, y, targets) for x, y, _ in m.scan_poses(0, plan)]
        m.apply(0, plan, scans)
        m.end_step()
    out = m.result()
    assert len(taken) == 25
    for c in STEP_COLUMNS:
        np.testing.assert_array_equal(out.columns[c], res.columns[c], err_msg=c)
    np.testing.assert_array_equal(out.belief.state, res.belief.state)


def test_a_fleet_stepped_from_outside_equals_run_mission():
    d = small_dict()
    d["drone"].update(count=3, scan_interval_s=30.0)
    sc = from_dict(d)
    res = fly(sc, "bayes-true", seed=2, steps=8)
    s = streams(2, 0, "bayes-true")
    targets = place_targets(s.targets, sc)
    rngs = [s.sensing] + [drone_sensing(2, 0, "bayes-true", i) for i in (1, 2)]
    sim = Simulator(world(sc).grid, world(sc).truth)
    m = Mission(sc, "bayes-true", targets, start_poses(sc, s.jitter), steps=8,
                planner_rng=s.planner)  # fmt: skip
    while not m.done:
        m.begin_step()
        for i in range(3):
            plan = m.plan(i)
            m.apply(
                i, plan, [sim.scan(rngs[i], x, y, targets) for x, y, _ in m.scan_poses(i, plan)]
            )
        m.end_step()
    for c in STEP_COLUMNS:
        np.testing.assert_array_equal(m.result().columns[c], res.columns[c], err_msg=c)


class _Watched(NumpyThreatMap):
    calls: list[tuple[float, float]] = []

    def predict(self, t0, t1):
        type(self).calls.append((t0, t1))


def test_predict_comes_before_every_decision_and_scan_in_time_order():
    # three scans per 120 s action, two drones: predict(t0, t1) is called with t0 the
    # belief's time and t1 the next event's, never backwards, ending at the last scan
    d = small_dict()
    d["drone"].update(count=2, scan_interval_s=40.0, durations_s=[120.0])
    d["search"]["bayes_reward"] = "single"
    sc = from_dict(d)
    w = world(sc)
    register_belief(
        "watched",
        lambda sc, name: _Watched(
            w.grid, w.true_curve, sc.sensor.false_alarm, 0.8, 0.8, sc.sensor.max_range_m
        ),
    )
    _Watched.calls = []
    try:
        res = fly(sc, "watched", seed=0, steps=3)
    finally:
        del _BELIEFS["watched"]
    calls = _Watched.calls
    assert calls[0][0] == 0.0
    for (a0, a1), (b0, _) in zip(calls, calls[1:], strict=False):
        assert a0 < a1 and a1 == b0  # each from the last event's time, forward
    assert calls[-1][1] == res.columns["time_s"].max() == 360.0
    # every scan time is an event: 40, 80, 120 s, ... (the decisions at 0, 120, 240 s fall
    # on scan times of the drone before, so they add no call of their own)
    assert [c[1] for c in calls] == [40.0 * i for i in range(1, 10)]


# -- outputs as a library -------------------------------------------------------------------------
def test_a_library_user_writes_the_run_files_in_one_call(small, tmp_path):
    res, written, notes = fly_and_write(small, "possibilistic", 3, tmp_path, steps=5,
                                        figures=False)  # fmt: skip
    assert written == ["steps.csv", "targets.csv", "estimates.csv", "summary.json", "history.npz"]
    assert not notes
    lines = (tmp_path / "steps.csv").read_text().splitlines()
    assert lines[0].split(",") == list(STEP_COLUMNS) and len(lines) == 6
    same = fly(small, "possibilistic", 3, steps=5, stop_epsilon=0.0)
    assert float(lines[-1].split(",")[STEP_COLUMNS.index("ospa_m")]) == same.final()["ospa_m"]


def test_a_new_format_is_one_writer_and_its_registration(small, tmp_path):
    def write_final_json(ctx):
        (ctx.out / "final.txt").write_text(f"{ctx.method} {ctx.result.final()['ospa_m']!r}\n")
        return ["final.txt"]

    register_writer("mission", "final-text", write_final_json, "the final OSPA as text")
    try:
        res = fly(small, "bayes-true", 1, steps=3, stop_epsilon=0.0)
        rec = MissionRecorder(small, 3)
        written, _ = write_mission(tmp_path, res, small, 1, rec, figures=False,
                                   only=["summary", "final-text"])  # fmt: skip
    finally:
        unregister_writer("mission", "final-text")
    assert written == ["summary.json", "final.txt"]
    assert (tmp_path / "final.txt").read_text() == f"bayes-true {res.final()['ospa_m']!r}\n"


# -- numba's cache across kernel files ----------------------------------------------------------
PROBE = textwrap.dedent(
    """
    import json
    import numpy as np
    from possearch.belief import BayesMap
    from possearch.planning import _search
    from possearch.planning.base import PlanView, end_poses
    from possearch.planning.lookahead import LookaheadPlanner
    from possearch.world.grid import Grid
    from possearch.world.motion import ActionSet
    from possearch.world.sensor import GaussianCurve, SensorKnowledge
    # one lookahead-2 decision on a tiny Bayes map: the compiled search driver of
    # planning/_search.py with the Bayes overloads of belief/_bayes_kernels.py inlined
    g = Grid(8, 8, 100.0)
    b = BayesMap(g, SensorKnowledge(None, 0.01, max_range_m=300.0), GaussianCurve(150.0, 60.0))
    acts = ActionSet((-0.05, 0.0, 0.05), (10.0,), 0.0)
    view = PlanView(g, np.array([[400.0, 100.0, np.pi / 2]]), 0, 10.0, acts, b, 1e-9)
    LookaheadPlanner(2).compiled_best(view, *end_poses(view))
    st = _search.sequence_scores.stats
    hits, misses = sum(st.cache_hits.values()), sum(st.cache_misses.values())
    print(json.dumps({"hits": hits, "misses": misses}))
    """
)


def _probe(tree: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree / "src")}
    env.pop("NUMBA_CACHE_DIR", None)
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=tree, env=env, capture_output=True,
                         text=True, timeout=600, check=True)  # fmt: skip
    import json

    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_a_changed_belief_kernel_recompiles_the_planning_drivers(tmp_path):
    # a copy of the package whose __pycache__ holds numba's cache; the lookahead driver in
    # planning/_search.py inlines the belief's overloads from belief/_bayes_kernels.py
    tree = tmp_path / "tree"
    shutil.copytree(SRC, tree / "src" / "possearch",
                    ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    first = _probe(tree)
    assert first["misses"] >= 1 and first["hits"] == 0  # compiled, then cached
    again = _probe(tree)
    assert again["hits"] >= 1 and again["misses"] == 0  # loaded from the cache
    kernels = tree / "src" / "possearch" / "belief" / "_bayes_kernels.py"
    kernels.write_text(kernels.read_text() + "\n# an edit of the belief kernels only\n")
    after = _probe(tree)
    assert after["misses"] >= 1 and after["hits"] == 0  # the dependent driver recompiled
