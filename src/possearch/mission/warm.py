"""Compile (or load from numba's cache) every kernel a mission runs, before it runs.

A pool of forked workers inherits the parent's compiled kernels: warming them once in the
parent spares every worker its own compile (first run, empty cache) or its own cache load
(about a second per process). Warming flies one step of each method on each distinct kind
of scenario (its belief's and the truth's compiled record types, its planner) and drives the
incremental OSPA through an add and a removal, whose kernels a first step may not reach.
The results are discarded; nothing of a real run's streams is drawn.

On a first run (an empty cache) the compile is split over two processes: a forked child
compiles what every mission shares (the truth's scan, the sensing area, the tie rule and
admissibility, the OSPA assignment, the accounting of SPEC §11.2) into numba's cache while
the parent compiles the beliefs' and planners' kernels; the parent then loads the child's
from the cache. With a warm cache, or where the cache cannot be written, the child's work
is only lost time on the other core.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable

import numpy as np

from possearch._jit import typeof
from possearch._process import become_child
from possearch.accounting import Accountant
from possearch.assignment import IncrementalOSPA
from possearch.config.schema import Scenario
from possearch.methods import make_belief, parse_method
from possearch.mission.batch import fly
from possearch.mission.stepper import Mission
from possearch.planning.base import end_poses, pick
from possearch.world.build import world
from possearch.world.sensor import Simulator


def signature(scenario: Scenario, method: str) -> tuple[str, ...]:
    """What decides which kernels a mission compiles: the planner, the scan rule, the fleet
    rule and the numba types of the belief's and the truth's records."""
    m = parse_method(method)
    b = make_belief(scenario, m)
    form = b.form
    sim = Simulator(world(scenario).grid, world(scenario).truth)
    return (
        m.planner,
        str(scenario.drone.scan_interval_s > 0.0),
        str(scenario.drone.count > 1),
        str(typeof(form[0])) if form is not None else type(b).__name__,
        str(typeof(sim.form)),
    )


#: the most scenarios per method whose kind is examined (a huge sweep's other points rarely
#: differ in kind; a worker that meets a new one compiles it itself)
MAX_EXAMINED = 16


def _distinct(pairs: Iterable[tuple[Scenario, str]]) -> list[tuple[Scenario, str]]:
    seen: set[tuple[str, ...]] = set()
    examined: dict[str, int] = {}
    out = []
    for scenario, method in pairs:
        if examined.get(method, 0) >= MAX_EXAMINED:
            continue
        examined[method] = examined.get(method, 0) + 1
        try:
            key = signature(scenario, method)
        except Exception:  # noqa: BLE001 - a method that fails is reported by its own runs
            continue
        if key not in seen:
            seen.add(key)
            out.append((scenario, method))
    return out


def warm_shared(scenario: Scenario, method: str) -> None:
    """Compile what every mission on ``scenario`` runs whatever its method: the truth's
    scan and sensing area, admissibility and the tie rule, the OSPA assignment, the
    accounting of the path."""
    w = world(scenario)
    g = w.grid
    x, y = (float(v) for v in g.centres[int(np.flatnonzero(g.active)[0])])
    scan = Simulator(g, w.truth).scan(np.random.default_rng(0), x, y, np.array([[x, y]]))
    Accountant.for_world(w, None).scan(scan.fov_cells, scan.fov_ranges, x, y)
    view = Mission(scenario, method).view(0)
    ex, ey, _, _ = end_poses(view)
    pick(view, np.zeros(len(w.actions)), ex, ey, np.ones(len(w.actions), dtype=bool))
    ospa = IncrementalOSPA(np.array([[0.0, 0.0], [3.0, 4.0]]), 10.0, 1.0)
    ospa.add_many([0, 1], np.array([[0.0, 1.0], [3.0, 3.0]]))
    ospa.remove(0)
    _ = ospa.value


def warm(pairs: Iterable[tuple[Scenario, str]], parallel: bool = True) -> int:
    """Fly one step of each distinct ``(scenario, method)`` kind (see the module's
    docstring); returns how many flew. Best effort: a method that fails here is skipped
    (its own runs report the failure)."""
    todo = _distinct(pairs)
    if not todo:
        return 0
    child = _fork_shared(*todo[0]) if parallel and cache_is_cold() else None
    try:
        for scenario, method in todo:  # the beliefs' and planners' kernels, here
            _quietly(_warm_belief, scenario, method)
    finally:
        if child is not None:
            _wait(child)
    _quietly(warm_shared, *todo[0])
    flown = 0
    for scenario, method in todo:
        flown += _quietly(fly, scenario, method, seed=0, run=0, steps=1)
    return flown


def _warm_belief(scenario: Scenario, method: str) -> None:
    b = make_belief(scenario, method)
    g = world(scenario).grid
    cells = np.flatnonzero(g.active)[:2].astype(np.int64)
    xy = g.centres[cells]
    b.rewards_at(xy[:, 0].copy(), xy[:, 1].copy(), np.ones(xy.shape[0], dtype=bool))
    b.update_reports(cells, np.zeros(cells.size), cells[:1].copy())


def _quietly(fn: Callable[..., object], *args: object, **kw: object) -> bool:
    try:
        fn(*args, **kw)
    except Exception:  # noqa: BLE001 - a method that fails is reported by its own runs
        return False
    return True


def cache_is_cold() -> bool:
    """Whether numba's cache holds no kernels of this build for the shared kernels (the
    truth's scan stands for them): a first run, or the first after a kernel changed."""
    from possearch.world._scan import scan_reports

    try:
        index = scan_reports._cache._cache_file._load_index()  # numba's cache index
    except Exception:  # another numba: assume cold, the split only costs a fork
        return True
    return not index


def warm_first_run(scenario: Scenario, method: str) -> None:
    """Before a single mission: on an empty cache, the two-process compile of :func:`warm`;
    with a warm cache nothing (the mission loads its kernels as it goes)."""
    if cache_is_cold():
        warm([(scenario, method)])


def _fork_shared(scenario: Scenario, method: str) -> int | None:
    """A child process that compiles the shared kernels into the cache; None where forking
    is not available."""
    if not hasattr(os, "fork"):
        return None
    parent = os.getpid()
    try:
        pid = os.fork()
    except OSError:
        return None
    if pid == 0:  # the child: compile, then leave at once (no atexit, no buffers of ours)
        code = 0
        try:
            become_child(parent)  # Ctrl-C is the parent's
            warm_shared(scenario, method)
        except BaseException:
            code = 1
        os._exit(code)
    return pid


def _wait(pid: int) -> None:
    try:
        os.waitpid(pid, 0)
    except ChildProcessError:  # pragma: no cover - already reaped
        pass
