"""Compiled sensing-area geometry: the production twin of :meth:`Grid.disks`.

Every kernel that visits a sensing area gathers it here, from the same bounding box and
in the same row-major order as the NumPy reference, so the cell sets agree exactly.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from possearch._jit import njit


class GridForm(NamedTuple):
    """The grid as the kernels take it: sides, cell size, flat active flags."""

    nx: int
    ny: int
    cell_m: float
    active: NDArray[np.bool_]


@njit(cache=True)
def box(x, y, g, radius):
    """The bounding box of :meth:`Grid.disks`: origin and sides, in cells."""
    half = int(math.ceil(radius / g.cell_m)) + 1
    side = 2 * half
    sx = min(side, g.nx)
    sy = min(side, g.ny)
    ix0 = min(max(int(math.floor(x / g.cell_m - 0.5)) - half + 1, 0), g.nx - sx)
    iy0 = min(max(int(math.floor(y / g.cell_m - 0.5)) - half + 1, 0), g.ny - sy)
    return ix0, iy0, sx, sy


@njit(cache=True)
def buffers(g, radius):
    """Scratch arrays that can hold the cells and ranges of any one sensing area."""
    _, _, sx, sy = box(0.0, 0.0, g, radius)
    return np.empty(sx * sy, dtype=np.int64), np.empty(sx * sy)


@njit(cache=True)
def gather(x, y, g, radius, alt, cells, ranges):
    """Write the sensing area of ``(x, y)`` into ``cells``/``ranges``; return its size.

    Active cells within ``radius`` (slant), row-major. Gathering first and summing in a
    second loop lets the processor overlap the work of consecutive cells.
    """
    ix0, iy0, sx, sy = box(x, y, g, radius)
    s = g.cell_m
    m = 0
    for oy in range(sy):
        iy = iy0 + oy
        dy = (iy + 0.5) * s - y
        row = iy * g.nx
        for ox in range(sx):
            ix = ix0 + ox
            dx = (ix + 0.5) * s - x
            r = math.sqrt(dx * dx + dy * dy + alt * alt)
            if r <= radius and g.active[row + ix]:
                cells[m] = row + ix
                ranges[m] = r
                m += 1
    return m


@njit(cache=True)
def disk(x, y, g, radius, alt):
    """Sorted cells of the sensing area of one pose and their slant ranges."""
    cells, ranges = buffers(g, radius)
    m = gather(x, y, g, radius, alt, cells, ranges)
    return cells[:m], ranges[:m]


@njit(cache=True)
def active_cell(x, y, g):
    """The active cell holding point (x, y), or -1 (outside S or inactive)."""
    width = g.nx * g.cell_m
    height = g.ny * g.cell_m
    if not (0.0 <= x <= width and 0.0 <= y <= height):
        return -1
    ix = min(math.floor(x / g.cell_m), g.nx - 1)
    iy = min(math.floor(y / g.cell_m), g.ny - 1)
    c = int(iy) * g.nx + int(ix)
    return c if g.active[c] else -1
