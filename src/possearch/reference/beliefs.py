"""A belief's NumPy path, called explicitly: the oracle of its compiled kernels.

The NumPy functions every belief implements (``params``, ``posterior``, ``uncertainty``,
``presence``, ``expected_uncertainty``) are the readable science; a NumPy-only belief runs on
them in production (:class:`~possearch.belief.base.GridBelief` falls back to them when it
has no compiled form). For a compiled belief these functions run the same NumPy path on
purpose, so that tests can compare the two.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from possearch.belief.base import GridBelief


def rewards(
    belief: GridBelief,
    ex: NDArray[np.float64],
    ey: NDArray[np.float64],
    admissible: NDArray[np.bool_],
) -> NDArray[np.float64]:
    """:meth:`~possearch.belief.base.GridBelief.rewards_at` in NumPy."""
    return belief.numpy_rewards(ex, ey, admissible)


def update(
    belief: GridBelief,
    cells: NDArray[np.int64],
    ranges: NDArray[np.float64],
    report: NDArray[np.bool_],
) -> None:
    """:meth:`~possearch.belief.base.GridBelief.update` in NumPy (the belief changes)."""
    belief.numpy_update(cells, ranges, report)


def full_information(belief: GridBelief) -> float:
    """The information summed afresh over the active cells (the oracle of the incremental
    sum the belief keeps)."""
    g = belief.grid
    return float(np.sum(belief.uncertainty(belief.state[:, g.active]))) / belief.n_active
