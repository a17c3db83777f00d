"""The simulator's scan in NumPy: the oracle of the compiled
:class:`~possearch.world.sensor.Simulator`."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from possearch.world.grid import Grid
from possearch.world.sensor import Scan, SensorTruth


def simulate_scan(
    rng: np.random.Generator,
    grid: Grid,
    x: float,
    y: float,
    targets: NDArray[np.float64],
    truth: SensorTruth,
) -> Scan:
    """The NumPy reference of one scan from ``(x, y)`` (SPEC §2.2, §2.3)."""
    fov_cells, fov_ranges = grid.disk(x, y, truth.max_range_m, truth.altitude_m)
    return scan_in_area(rng, grid, x, y, targets, truth, fov_cells, fov_ranges)


def scan_in_area(
    rng: np.random.Generator,
    grid: Grid,
    x: float,
    y: float,
    targets: NDArray[np.float64],
    truth: SensorTruth,
    fov_cells: NDArray[np.int64],
    fov_ranges: NDArray[np.float64],
) -> Scan:
    """One scan from ``(x, y)`` whose sensing area (sorted active cells) is already known.

    Each target within ``max_range`` is detected with probability ``truth.pd(range)``
    and reported at range ``r + N(0, sigma_r^2)``, bearing ``b + N(0, sigma_b^2)``
    (range noise on the horizontal range); a report outside S or in an inactive cell is
    dropped. Each cell of the sensing area gets a false alarm with probability F; its
    position is uniform in the cell, so its cell is that cell. The draws per call have a
    fixed shape for a given pose (``n_targets`` uniforms, ``2 x n_targets`` normals,
    ``len(fov_cells)`` uniforms, in that order), so a stream replays exactly.
    """
    n_t = targets.shape[0]
    dx = targets[:, 0] - x
    dy = targets[:, 1] - y
    horiz = np.hypot(dx, dy)
    slant = np.sqrt(horiz * horiz + truth.altitude_m**2)
    p = np.where(slant <= truth.max_range_m, truth.pd(slant), 0.0)
    u = rng.random(n_t)
    noise = rng.standard_normal((2, n_t))
    detected = u < p
    r_rep = horiz + truth.sigma_range_m * noise[0]
    b_rep = np.arctan2(dy, dx) + truth.sigma_bearing_rad * noise[1]
    xr = x + r_rep * np.cos(b_rep)
    yr = y + r_rep * np.sin(b_rep)
    target_cells = grid.active_cell_of(xr[detected], yr[detected])
    fa = rng.random(fov_cells.shape[0]) < truth.false_alarm
    cells = np.concatenate([target_cells[target_cells >= 0], fov_cells[fa]])
    return Scan(fov_cells, fov_ranges, np.unique(cells), detected)
