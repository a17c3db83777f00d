"""The estimate set of a mission, its true positives and its OSPA, kept incrementally."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from possearch.assignment import IncrementalOSPA
from possearch.metrics import ospa
from possearch.world.grid import Grid


class EstimateTracker:
    """The estimate set, its true positives and its OSPA, kept incrementally.

    OSPA follows the estimate set through :class:`~possearch.assignment.IncrementalOSPA`,
    which repairs the optimal assignment after each change instead of solving it afresh.
    """

    def __init__(self, grid: Grid, targets: NDArray[np.float64], cutoff: float, order: float):
        self.grid = grid
        self.targets = targets
        self.target_cells = {int(c) for c in grid.cell_of(targets[:, 0], targets[:, 1])}
        self.cells: set[int] = set()
        self.tp = 0
        self._ospa = IncrementalOSPA(targets, cutoff, order)

    def reset_from(self, mask: NDArray[np.bool_]) -> None:
        on = np.nonzero(mask)[0]
        self.apply(on, np.ones(on.size, dtype=bool))

    def apply(self, flipped: NDArray[np.int64], now: NDArray[np.bool_]) -> None:
        if flipped.size == 0:
            return
        added = []
        for c, on in zip(flipped.tolist(), now.tolist(), strict=True):
            if on:
                self.cells.add(c)
                self.tp += c in self.target_cells
                added.append(c)
            else:
                self.cells.discard(c)
                self.tp -= c in self.target_cells
                self._ospa.remove(c)
        if added:
            self._ospa.add_many(added, self.grid.cell_centre(np.asarray(added, dtype=np.int64)))

    @property
    def ospa(self) -> float:
        return self._ospa.value


class MovingTracker:
    """The same summaries for objects that move (SPEC §12.6), recomputed at each step's time
    from the belief's located objects and the truth's positions then: an estimate is a true
    positive when the active cell that holds it holds an object (each object counted once:
    ``tp`` is the number of objects located), and OSPA compares the two point sets."""

    def __init__(self, grid: Grid, truth, belief, cutoff: float, order: float) -> None:
        self.grid = grid
        self.truth = truth
        self.belief = belief
        self.cutoff = float(cutoff)
        self.order = float(order)
        self.cells: list[int] = []
        self.tp = 0
        self._ospa = 0.0 if truth is None or truth.n == 0 else self.cutoff

    def apply(self, flipped: NDArray[np.int64], now: NDArray[np.bool_]) -> None:
        """Nothing to book per scan: the step's summaries are read at its time."""

    def at(self, t: float) -> None:
        """The summaries at time ``t``."""
        est = self.belief.estimates_at(t)
        truths = np.zeros((0, 2)) if self.truth is None else self.truth.at(t)
        g = self.grid
        e_cells = g.active_cell_of(est[:, 0], est[:, 1]) if est.size else np.zeros(0, np.int64)
        t_cells = g.active_cell_of(truths[:, 0], truths[:, 1]) if truths.size else e_cells[:0]
        self.cells = e_cells.tolist()
        held = set(e_cells[e_cells >= 0].tolist())
        self.tp = int(sum(1 for c in t_cells.tolist() if c >= 0 and c in held))
        self._ospa = ospa(est, truths, self.cutoff, self.order)

    @property
    def ospa(self) -> float:
        return self._ospa
