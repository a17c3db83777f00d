"""The sensing area computed over every cell: the oracle of
:meth:`possearch.world.grid.Grid.disk`."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from possearch.world.grid import Grid


def naive_disk(
    grid: Grid, x: float, y: float, radius_m: float, altitude_m: float = 0.0
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Same as :meth:`~possearch.world.grid.Grid.disk`, computed over every cell."""
    c = grid.centres
    r = np.sqrt((c[:, 0] - x) ** 2 + (c[:, 1] - y) ** 2 + altitude_m**2)
    cells = np.nonzero((r <= radius_m) & grid.active)[0].astype(np.int64)
    return cells, r[cells]
