"""The estimate set of a mission, its true positives and its OSPA, kept incrementally."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from possearch.assignment import IncrementalOSPA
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
