"""The moving-object bound (issue 36, SPEC §12.6): Brown's forward-and-backward iteration
against a brute-force optimum on a tiny case, against §11.2's water-filling when every
particle stands still, and never below a flown path's POS."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from possearch.accounting import Allocation
from possearch.accounting_drift import MovingBound, brown_bound


def objective(cells, p, phis):
    e = np.zeros(p.size)
    for s, phi in enumerate(phis):
        for i in range(p.size):
            if cells[s, i] >= 0:
                e[i] += phi[cells[s, i]]
    return float(np.sum(p * (1 - np.exp(-e))))


def test_brown_equals_a_brute_force_optimum_on_a_tiny_case():
    """Three cells, two periods, four particles that move between the cells: every split of
    each period's effort on a 0.05 grid of the simplex (231 splits a period, 53 361 pairs),
    against the iteration."""
    cells = np.array([[0, 0, 1, 2], [1, 2, 2, 0]])
    p = np.array([0.4, 0.3, 0.2, 0.1])
    z = np.array([1.0, 0.7])
    step = 0.05
    grid = [np.array(v) for v in itertools.product(np.arange(0, 1 + 1e-9, step), repeat=3)
            if abs(sum(v) - 1.0) < 1e-9]  # fmt: skip
    best = 0.0
    for a in grid:
        for b in grid:
            best = max(best, objective(cells, p, [a * z[0], b * z[1]]))
    f = np.zeros((2, 4))
    value, upper = brown_bound(cells, p, z, f, 3, 200, 1e-10)
    assert value >= best - 1e-9  # the grid's best is feasible: the optimum is at least it
    assert value <= upper + 1e-12
    assert upper - value < 1e-8  # converged: the optimum, to the grid's coarseness above
    assert value - best < 2e-3  # and the grid's best is within its step of it


def test_standing_still_it_is_the_static_water_filling():
    rng = np.random.default_rng(1)
    n, cells_n = 400, 30
    where = rng.integers(0, cells_n, n)
    cells = np.tile(where, (12, 1))
    p = np.full(n, 1.0 / n)
    z = rng.uniform(0.1, 1.0, 12)
    _, upper = brown_bound(cells, p, z, np.zeros((12, n)), cells_n, 200, 1e-9)
    q = np.bincount(where, weights=p, minlength=cells_n)
    want = Allocation.of(q).bound(float(z.sum()))
    assert upper == pytest.approx(want, rel=1e-6)


def test_the_bound_holds_any_allocation_and_warm_starts():
    rng = np.random.default_rng(2)
    n, c = 300, 40
    cells = rng.integers(-1, c, (15, n))
    p = np.full(n, 1.0 / n)
    z = rng.uniform(0.2, 2.0, 15)
    mb = MovingBound(c, n)
    for s in range(15):
        mb.add(cells[s], z[s])
    ub = mb.bound()
    for _ in range(20):  # random allocations of the same efforts never beat it
        phis = [rng.dirichlet(np.ones(c)) * z[s] for s in range(15)]
        assert objective(cells, p, phis) <= ub + 1e-12
    again = mb.bound()  # warm: at most the first's (a bound from a better allocation)
    assert again <= ub + 1e-12 and again >= ub * (1 - 1e-3)
    assert math.isnan(MovingBound(c, n).bound())
