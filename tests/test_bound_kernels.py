"""The compiled entry points bound to an owner's own arguments (``possearch._jit.compiled_for``):
the same numbers as numba's dispatcher, and never given an argument of another kind.

A belief's rewards and update and the simulator's scan call their kernel's entry point once
bound (numba's dispatcher types every argument at every call, NamedTuples slowly); what comes
from outside is checked, the owner's own arrays are compared by identity (a copy's new state
binds again), and anything else goes through the dispatcher."""

from __future__ import annotations

import numpy as np
import pytest

from possearch.config.scenario import load_config
from possearch.methods import make_belief
from possearch.world.build import world
from possearch.world.sensor import Simulator


def _frozen(a: np.ndarray) -> np.ndarray:
    b = a.copy()
    b.setflags(write=False)
    return b


@pytest.fixture(scope="module")
def paper():
    return load_config("paper")


@pytest.mark.parametrize("method", ["possibilistic", "bayes-true", "bayes-mid"])
def test_a_beliefs_bound_rewards_and_update_equal_the_dispatchers(paper, method):
    """Scan after scan on one belief (bound) and a twin whose bindings are dropped before
    every call (the dispatcher): the same rewards and maps to the last bit; odd poses (a
    read-only vector, a strided view) and odd sensing areas (int32 cells) go
    through the dispatcher with the same numbers; a copy binds to its own state."""
    w = world(paper)
    sim = Simulator(w.grid, w.truth)
    a, b = make_belief(paper, method), make_belief(paper, method)
    rng = np.random.default_rng(5)
    ex = rng.uniform(0.0, w.grid.width_m, 18)
    ey = rng.uniform(0.0, w.grid.height_m, 18)
    ok = rng.uniform(size=18) > 0.2
    for x, y in rng.uniform(5_000.0, 45_000.0, (25, 2)):
        got = a.rewards_at(ex, ey, ok)
        b._bound_rewards = None
        want = b.rewards_at(ex, ey, ok)
        assert got.tobytes() == want.tobytes()
        assert not hasattr(a._bound_rewards[-1], "py_func")  # an entry point, not the dispatcher
        if a.capabilities().contending:  # Bayes with the exact reward: the greedy's rewards
            got = a.contending_rewards(ex, ey, ok, 1e-9)
            b._bound_contending = None
            assert got.tobytes() == b.contending_rewards(ex, ey, ok, 1e-9).tobytes()
            assert not hasattr(a._bound_contending[-1], "py_func")
            odd = a.contending_rewards(_frozen(ex), ey, ok, 1e-9)
            assert odd.tobytes() == got.tobytes()
        cells, ranges = sim.sensing_area(float(x), float(y))
        reports = cells[rng.uniform(size=cells.size) < 0.05]
        fa = a.update_reports(cells, ranges, reports)
        b._bound_update = None
        fb = b.update_reports(cells, ranges, reports)
        assert not hasattr(a._bound_update[-1], "py_func")
        for u, v in zip(fa, fb, strict=True):
            assert u.tobytes() == v.tobytes()
        assert a.state.tobytes() == b.state.tobytes() and a.u_sum == b.u_sum
    want = a.rewards_at(ex, ey, ok)
    for odd in ((_frozen(ex), ey, ok), (np.repeat(ex, 2)[::2], ey, ok), (ex, ey, _frozen(ok))):
        assert a.rewards_at(*odd).tobytes() == want.tobytes()
    c = a.copy()
    assert c.rewards_at(ex, ey, ok).tobytes() == want.tobytes()
    assert c._bound_rewards is not None and c._bound_rewards[1] is c.state
    cells, ranges = sim.sensing_area(20_000.0, 20_000.0)
    reports = cells[::7]
    a2 = a.copy()
    a.update_reports(cells.astype(np.int32), ranges, reports)  # the dispatcher
    a2.update_reports(cells, ranges, reports)  # bound (to a2's state)
    assert a.state.tobytes() == a2.state.tobytes()


def test_the_simulators_bound_scan_equals_the_dispatchers(paper):
    """The same streams give the same scans whether the kernel's entry point is bound or
    dropped before every scan, and a position or targets of another kind (a NumPy float, a
    read-only or Fortran-ordered array) go through the dispatcher with the same result."""
    w = world(paper)
    one, two = Simulator(w.grid, w.truth), Simulator(w.grid, w.truth)
    targets = np.random.default_rng(2).uniform(0.0, 50_000.0, (80, 2))
    r1, r2 = np.random.default_rng(9), np.random.default_rng(9)
    for x, y in np.random.default_rng(3).uniform(0.0, 50_000.0, (40, 2)).tolist():
        s1 = one.scan(r1, x, y, targets)
        two._bound = None
        s2 = two.scan(r2, x, y, targets)
        for u, v in zip(s1, s2, strict=True):
            assert u.tobytes() == v.tobytes()
    assert not hasattr(one._bound[-1], "py_func")
    for x, y, t in ((np.float64(25_000.0), 25_000.0, targets),
                    (25_000.0, 25_000.0, _frozen(targets)),
                    (25_000.0, 25_000.0, np.asfortranarray(targets))):  # fmt: skip
        s1 = one.scan(np.random.default_rng(1), x, y, t)
        s2 = one.scan(np.random.default_rng(1), 25_000.0, 25_000.0, targets)
        for u, v in zip(s1, s2, strict=True):
            assert u.tobytes() == v.tobytes()
