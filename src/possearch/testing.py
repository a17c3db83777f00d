"""Conformance suites for what an outside author adds: a belief, a planner, an output writer.

As scikit-learn's ``check_estimator`` does for an estimator, each function runs the checks
that possearch's stepper, planners and command line rely on, and raises an
``AssertionError`` naming the check and what it saw at the first failure; it returns the
names of the checks that passed. possearch's own tests run them on every built-in belief,
planner and writer (``tests/test_conformance.py``)::

    from possearch.testing import check_belief, check_planner, check_writer

    check_belief(my_factory)            # factory(scenario, name) -> GridBelief
    check_planner(my_planner_factory)   # factory(scenario, name) -> planner
    check_writer("mission", my_writer)  # writer(ctx) -> [file names]
    check_motion(my_paths)              # sample paths: n, at(t), take(idx)

A belief of static targets is checked on a small version of the paper's scenario, a belief
that declares ``moving`` on a small ``drift-piw``; pass ``scenario=`` to use your own. The
flights are short (``steps``) and seeded: a check that passes passes every time.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["check_belief", "check_motion", "check_planner", "check_writer", "small_dict",
           "small_scenario"]  # fmt: skip

#: the planners a belief must fly with (short budgets: the check is about the interface)
PLANNERS = ("greedy", "lookahead-2", "mcts", "lawnmower")


def small_dict(moving: bool = False) -> dict[str, Any]:
    """A small, fast scenario as plain data: the paper's on 20 km x 18 km with its curves x
    0.4 and 8 targets (possearch's own tests fly it), or drift-piw on 30 km x 30 km with the
    person in the water 8 km north of the drone and 1 000 particles; 40 steps."""
    import copy

    from possearch.config.presets import preset_dict

    if not moving:
        d = copy.deepcopy(preset_dict("paper"))
        d["name"] = "small"
        d["area"].update(width_m=20_000.0, height_m=18_000.0)
        d["targets"].update(count=8, corner_m=5_000.0)
        d["sensor"].update(max_range_m=4_000.0)
        d["sensor"]["pd_true"] = {"kind": "gaussian", "mu_m": 1_400.0, "sigma_m": 368.0}
        d["sensor"]["pd_a"] = {"kind": "gaussian", "mu_m": 1_200.0, "sigma_m": 320.0}
        d["sensor"]["pd_b"] = {"kind": "gaussian", "mu_m": 3_200.0, "sigma_m": 800.0}
        d["drone"].update(start_x_m=10_000.0, start_y_m=0.0, speed_mps=20.0)
    else:
        d = copy.deepcopy(preset_dict("drift-piw"))
        d["name"] = "small-drift"
        d["area"].update(width_m=30_000.0, height_m=30_000.0)
        d["drone"].update(start_x_m=15_000.0, start_y_m=0.0)
        d["drift"].update(lkp_x_m=15_000.0, lkp_y_m=8_000.0, lkp_sd_m=1_500.0, particles=1000)
    d["search"].update(max_steps=40)
    return d


def small_scenario(moving: bool = False) -> Any:
    """:func:`small_dict` as a scenario, mcts with 200 iterations (the suites' budget)."""
    from possearch.config.load import from_dict

    d = small_dict(moving)
    d.setdefault("planner", {})["iterations"] = 200
    return from_dict(d)


def _fail(check: str, what: str) -> None:
    raise AssertionError(f"{check}: {what}")


def _registered(kind: str, factory: Callable, name: str) -> Callable[[], None]:
    """Register ``factory`` under a private name for the flights; returns the undo."""
    from possearch import methods

    table: dict[str, Any] = methods._BELIEFS if kind == "belief" else methods._PLANNERS
    before = table.get(name)
    (methods.register_belief if kind == "belief" else methods.register_planner)(name, factory)

    def undo() -> None:
        if before is None:
            table.pop(name, None)
        else:
            table[name] = before

    return undo


def check_belief(
    factory: Callable[[Any, str], Any],
    scenario: Any = None,
    planners: tuple[str, ...] = PLANNERS,
    steps: int = 12,
) -> list[str]:
    """The belief conformance suite. ``factory(scenario, name)`` builds the belief (as
    :func:`possearch.register_belief` takes it). Checks: the public face
    (:class:`~possearch.belief.base.GridBelief`, :class:`~possearch.belief.base.Capabilities`),
    maps over the grid (uncertainty in [0, 1], presence in [-1, 1]), rewards finite and 0
    where not admissible, ``copy`` independent of the original (its maps and its random
    stream), ``update_reports`` returning the flipped cells, a reward of
    scans that does not fall with a scan more, ``predict`` forward, the same maps from the
    same updates (deterministic), and a short seeded mission with each of ``planners``."""
    passed: list[str] = []
    name = "_check_belief"
    undo = _registered("belief", factory, name)
    try:
        return _check_belief(factory, name, scenario, planners, steps, passed)
    finally:
        undo()


def _check_belief(factory, name, scenario, planners, steps, passed) -> list[str]:
    from possearch.belief.base import Capabilities, GridBelief
    from possearch.errors import ConfigError
    from possearch.mission.batch import fly
    from possearch.world.build import world
    from possearch.world.sensor import Simulator

    if scenario is not None:
        sc = scenario
        probe = factory(sc, name)
    else:  # a belief of static targets refuses a drift, and the reverse (one line each)
        try:
            sc = small_scenario(False)
            probe = factory(sc, name)
        except ConfigError:
            sc = small_scenario(True)
            probe = factory(sc, name)
    if not isinstance(probe, GridBelief):
        _fail("public face", f"the factory built a {type(probe).__name__}, not a GridBelief")
    caps = probe.capabilities()
    if not isinstance(caps, Capabilities):
        _fail("capabilities", f"capabilities() returned {caps!r}, not a Capabilities")
    if caps.reward not in ("exact", "hypothesis", "checking"):
        _fail("capabilities", f"reward {caps.reward!r} is not exact, hypothesis or checking")
    w = world(sc)
    b = factory(sc, name)
    if w.drift is not None:
        from possearch.seeding import streams

        b.draw(streams(0, 0, name).belief, float(sc.search.max_steps) * 120.0)
    passed.append("public face")
    g = w.grid
    # presence: a probability in [0, 1], or a possibilistic degree Pi1 - Pi0 in [-1, 1]
    for what, m, lo in (("presence_map", b.presence_map(), -1.0),
                        ("uncertainty_map", b.uncertainty_map(), 0.0)):  # fmt: skip
        m = np.asarray(m)
        if m.shape != (g.n_cells,):
            _fail("maps", f"{what} has shape {m.shape}, the grid {g.n_cells} cells")
        if not (np.all(np.isfinite(m)) and m.min() >= lo - 1e-12 and m.max() <= 1 + 1e-12):
            _fail("maps", f"{what} outside [{lo:g}, 1]: [{m.min():g}, {m.max():g}]")
    passed.append("maps in range")
    rng = np.random.default_rng(0)
    n = 12
    ex = rng.uniform(0.1, 0.9, n) * g.width_m
    ey = rng.uniform(0.1, 0.9, n) * g.height_m
    if caps.moving:
        x0, y0 = b.datum(0.0) or (0.5 * g.width_m, 0.5 * g.height_m)
        ex[: n // 2] = np.clip(x0 + rng.normal(0, 1000, n // 2), 0, g.width_m)
        ey[: n // 2] = np.clip(y0 + rng.normal(0, 1000, n // 2), 0, g.height_m)
    adm = np.arange(n) % 3 != 2
    times = np.full(n, 60.0) if caps.moving else None
    r = np.asarray(b.rewards_at(ex, ey, adm, times) if caps.moving else b.rewards_at(ex, ey, adm))
    if r.shape != (n,) or not np.all(np.isfinite(r)):
        _fail("rewards", f"rewards_at gave {r!r}")
    if np.any(r[~adm] != 0.0):
        _fail("rewards", "a reward where the pose is not admissible (must be 0)")
    passed.append("rewards")
    if caps.contending:
        for tie in (0.0, 1e-9, 0.05):
            some = np.asarray(b.contending_rewards(ex, ey, adm, tie))
            kept = np.isfinite(some)
            best = r[adm].max()
            if (some.shape != (n,) or not np.array_equal(some[kept], r[kept])
                    or np.any(some[~kept] != -np.inf)
                    or np.any(r[~kept] >= best - tie * abs(best))):  # fmt: skip
                _fail("contending", f"contending_rewards(tie {tie:g}) gave {some!r} where "
                                    f"rewards_at gave {r!r}")  # fmt: skip
        passed.append("contending")
    sim = Simulator(g, w.truth)
    x, y = float(ex[0]), float(ey[0])
    cells, ranges = sim.sensing_area(x, y)
    before = b.presence_map().copy()
    c = b.copy()
    pose = (x, y) if caps.moving else None
    if caps.moving:
        c.predict(0.0, 60.0)
    out = c.update_reports(cells, ranges, cells[:3], *((pose,) if pose else ()))
    if not (isinstance(out, tuple) and len(out) == 2):
        _fail("update", f"update_reports returned {out!r}, not (cells, flags)")
    flipped, flags = (np.asarray(o) for o in out)
    if flipped.shape != flags.shape or (flipped.size and (flipped.min() < 0 or
                                                          flipped.max() >= g.n_cells)):  # fmt: skip
        _fail("update", f"flipped cells {flipped!r} / flags {flags!r}")
    if not np.array_equal(b.presence_map(), before):
        _fail("copy", "updating a copy changed the original's presence map")
    passed.append("copy is independent")
    passed.append("update")
    d = b.copy()
    if caps.moving:
        d.predict(0.0, 60.0)
    d.update_reports(cells, ranges, cells[:3], *((pose,) if pose else ()))
    if not np.array_equal(np.asarray(c.presence_map()), np.asarray(d.presence_map())):
        _fail("deterministic", "the same update from the same state gave different maps")
    passed.append("deterministic")
    one = [(cells, ranges)]
    two = [(cells, ranges), sim.sensing_area(float(ex[1]), float(ey[1]))]
    kw: list[dict[str, Any]] = [{}, {}]
    if caps.moving:
        second = (float(ex[1]), float(ey[1]))
        kw = [{"times": [60.0], "poses": [(x, y)]},
              {"times": [60.0, 120.0], "poses": [(x, y), second]}]  # fmt: skip
    r1 = float(b.reward_of_scans(one, **kw[0]))
    r2 = float(b.reward_of_scans(two, **kw[1]))
    if not (np.isfinite(r1) and np.isfinite(r2)) or (caps.reward == "exact" and r2 < r1 - 1e-9):
        _fail("sequence", f"reward_of_scans: one scan {r1:g}, two {r2:g}")
    passed.append("sequence reward")
    p = b.copy().predict(0.0, 60.0)
    if p is not None and len(p) != 2:
        _fail("predict", f"predict returned {p!r}, not None or (cells, flags)")
    passed.append("predict")
    for planner in planners:
        if planner == "lawnmower" and caps.moving and w.drift is None:
            continue
        res = fly(sc, f"{name}:{planner}", 1, 0, steps)
        k = np.asarray(res.columns["k"])
        if k.size == 0 or not np.all(np.isfinite(np.asarray(res.columns["ospa_m"]))):
            _fail(f"flies with {planner}", "no steps, or an OSPA that is not finite")
        again = fly(sc, f"{name}:{planner}", 1, 0, steps)
        if not np.array_equal(np.asarray(res.columns["x_m"]), np.asarray(again.columns["x_m"])):
            _fail(f"flies with {planner}", "the same seed flew another path")
        passed.append(f"flies with {planner}")
    return passed


def check_planner(
    factory: Callable[[Any, str], Any],
    beliefs: tuple[str, ...] | None = None,
    scenario: Any = None,
    steps: int = 12,
) -> list[str]:
    """The planner conformance suite. ``factory(scenario, name)`` builds the planner (as
    :func:`possearch.register_planner` takes it). Checks: ``plan(view, rng)`` returns a
    :class:`~possearch.planning.base.Plan` with an action of the set and a whole number of
    evaluations; an admissible action whenever one is (the end pose inside S); the belief
    left as it was; the same action from the same stream; a short seeded mission with each
    built-in belief of ``beliefs`` (default: ``possibilistic`` and ``bayes-true`` on a small
    paper scenario; ``bayes-drift`` on a small drift-piw for a planner that refuses static
    targets, as the expanding square does)."""
    from possearch.errors import ConfigError
    from possearch.mission.batch import fly
    from possearch.mission.stepper import Mission
    from possearch.planning.base import Plan, end_poses

    passed: list[str] = []
    name = "_check_planner"
    undo = _registered("planner", factory, name)
    try:
        if scenario is not None:
            sc, todo = scenario, beliefs or ("possibilistic", "bayes-true")
        else:
            sc, todo = small_scenario(False), beliefs or ("possibilistic", "bayes-true")
            try:
                Mission(sc, f"{todo[0]}:{name}", None)
            except ConfigError:
                sc, todo = small_scenario(True), beliefs or ("bayes-drift",)
        for belief in todo:
            m = Mission(sc, f"{belief}:{name}", None)
            m.begin_step()
            # the drone 300 m inside the east edge, heading north: turns to the right leave
            # S, turns to the left do not
            g = m.grid
            m.poses[0] = (g.width_m - 300.0, 0.5 * g.height_m, 0.5 * np.pi)
            view = m.view(0)
            planner = m.planner
            _, _, _, adm = end_poses(view)
            if not (adm.any() and not adm.all()):
                _fail("admissible", "the check's pose should leave some actions admissible")
            maps = m.belief.presence_map().copy()
            a = planner.plan(view, np.random.default_rng(3))
            if not isinstance(a, Plan):
                _fail("plan", f"plan() returned {a!r}, not a Plan")
            if not (0 <= int(a.action) < len(view.actions)):
                _fail("plan", f"action {a.action} outside 0..{len(view.actions) - 1}")
            if int(a.evaluations) != a.evaluations or a.evaluations < 0:
                _fail("plan", f"evaluations {a.evaluations!r} is not a whole number >= 0")
            if adm.any() and not adm[int(a.action)]:
                _fail("admissible", f"action {a.action} leaves S while another does not")
            if not np.array_equal(m.belief.presence_map(), maps):
                _fail("belief untouched", "planning changed the belief's maps")
            b2 = planner.plan(view, np.random.default_rng(3))
            if int(b2.action) != int(a.action):
                _fail("deterministic", f"the same stream chose {a.action} then {b2.action}")
            res = fly(sc, f"{belief}:{name}", 1, 0, steps)
            if np.asarray(res.columns["k"]).size == 0:
                _fail(f"flies with {belief}", "no steps")
            passed.append(
                f"with {belief}: plan, admissible, belief untouched, deterministic, flies"
            )
    finally:
        undo()
    return passed


def check_writer(kind: str, write: Callable[[Any], list[str]], method: str = "possibilistic",
                 scenario: Any = None) -> list[str]:  # fmt: skip
    """The writer conformance suite, for any kind of :mod:`possearch.writers`: ``write`` is
    given the context of a small real output (a 10-step mission; a 2-run experiment; a sweep
    of two points; a mission's directory for ``"viewer"``) and must return the names of the
    files it wrote (each present and not empty; no other file appears or changes) and write
    the same bytes when called again on the same context."""
    from possearch.writers import KINDS, StudyOutput

    if kind not in KINDS:
        raise ValueError(f"check_writer: kind {kind!r}, one of {', '.join(KINDS)}")
    sc = scenario if scenario is not None else small_scenario()
    passed: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        out = root / "out"
        close: Callable[[], None] = lambda: None  # noqa: E731
        if kind == "mission":
            from possearch.mission import fly
            from possearch.outputs import MissionRecorder
            from possearch.outputs.mission import MissionOutput

            rec = MissionRecorder(sc, 10)
            res = fly(sc, method, 0, 0, 10, on_step=rec)
            out.mkdir()
            ctx: Any = MissionOutput(out, res, sc, 0, rec, False, 0, None)
        elif kind == "experiment":
            from possearch.experiment.runner import run_experiment
            from possearch.report.tables import load

            run_experiment(sc, root / "exp", [method, "bayes-true"], runs=2, steps=5)
            data = load(root / "exp")
            close = data.store.close
            out.mkdir()
            ctx = StudyOutput(out, data, False)
        elif kind == "sweep":
            from possearch.experiment.sweep import plan_sweep, run_sweep
            from possearch.report.sweep import load_sweep
            from possearch.report.tables import open_store

            cfg = root / "scenario.toml"
            cfg.write_text(sc.to_toml(), encoding="utf-8")
            plan = plan_sweep(config=cfg, sets=["search.tau=0.7,0.8"], methods=method, runs=1,
                              steps=5)  # fmt: skip
            run_sweep(plan, root / "sweep")
            store, _ = open_store(root / "sweep")
            close = store.close
            out.mkdir()
            ctx = StudyOutput(out, load_sweep(root / "sweep", store), False)
        else:  # viewer: a mission's directory, the page beside its files
            from possearch.outputs import fly_and_write
            from possearch.report.viewer import ViewerOutput

            fly_and_write(sc, method, 0, out, steps=10, figures=False)
            ctx = ViewerOutput(out)
        try:
            before = {p.name: p.read_bytes() for p in out.iterdir()}
            names = write(ctx)
            if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
                _fail("returns names", f"the writer returned {names!r}, not a list of file names")
            names = [Path(n).name for n in names]
            for n in names:
                p = out / n
                if not p.is_file() or p.stat().st_size == 0:
                    _fail("files", f"{n} was named but is missing or empty")
            after = {p.name: p.read_bytes() for p in out.iterdir()}
            touched = sorted(n for n in after if before.get(n) != after[n])
            if touched != sorted(set(names)):
                _fail("files", f"wrote {touched}, named {sorted(names)}")
            passed.append("writes the files it names")
            write(ctx)
            for n in names:
                if (out / n).read_bytes() != after[n]:
                    _fail("deterministic", f"{n} changed when written again")
            passed.append("deterministic")
        finally:
            close()
    return passed


def check_motion(paths: Any, times: tuple[float, ...] = (-3600.0, 0.0, 60.0, 1234.5, 7200.0),
                 grid: Any = None) -> list[str]:  # fmt: skip
    """The motion model conformance suite: ``paths`` are sample paths (SPEC §12.1, the
    :class:`~possearch.world.drift.Paths` protocol a particle belief reads): ``n``, ``at(t)``
    an ``(n, 2)`` array of finite positions (metres) for every time asked, the same twice,
    continuous in time (no jump over a second beyond 1 km), ``take(idx)`` the rows ``idx``,
    and the ensemble a particle belief builds on it reading the same positions (with the
    cells of ``grid``, default 100 x 90 km of 1 km cells)."""
    from possearch.world.drift import Ensemble
    from possearch.world.grid import Grid

    passed: list[str] = []
    n = int(paths.n)
    if n < 1:
        _fail("n", f"n = {n}: a motion model has at least one path")
    for t in times:
        x = np.asarray(paths.at(float(t)))
        if x.shape != (n, 2) or not np.all(np.isfinite(x)):
            _fail("at", f"at({t:g}) has shape {x.shape} or values that are not finite")
        if not np.array_equal(x, np.asarray(paths.at(float(t)))):
            _fail("deterministic", f"at({t:g}) changed when asked again")
        step = np.abs(np.asarray(paths.at(float(t) + 1.0)) - x).max()
        if step > 1000.0:
            _fail("continuous", f"a path moved {step:g} m in the second after t = {t:g}")
    passed += ["at", "deterministic", "continuous"]
    idx = np.arange(0, n, 2, dtype=np.int64)
    sub = paths.take(idx)
    for t in times:
        if not np.array_equal(np.asarray(sub.at(float(t))), np.asarray(paths.at(float(t)))[idx]):
            _fail("take", f"take(idx).at({t:g}) is not at({t:g})[idx]")
    passed.append("take")
    g = grid if grid is not None else Grid(100, 90, 1000.0)
    e = Ensemble.of(paths)
    for t in times:
        pos, cells = e.read(float(t), g.form)
        want = np.asarray(paths.at(float(t)))
        if not np.array_equal(pos, want) or not np.array_equal(
            cells, g.active_cell_of(want[:, 0], want[:, 1])
        ):
            _fail("ensemble", f"the ensemble's read at {t:g} is not the paths' positions")
    passed.append("ensemble")
    return passed
