"""True targets and start poses (SPEC §7, §10.3, §10.5): where the world begins."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from possearch.world.grid import Grid


def corner_regions(grid: Grid, corner_m: float, count: int) -> list[tuple[NDArray[np.int64], int]]:
    """The active cells of the north-west and south-east corner squares, and how many
    targets each holds: ``ceil(count/2)`` in the north-west, the rest in the south-east."""
    k = round(corner_m / grid.cell_m)
    n_nw = math.ceil(count / 2)
    local = np.arange(k * k, dtype=np.int64)
    out = []
    for n, ix0, iy0 in ((n_nw, 0, grid.ny - k), (count - n_nw, grid.nx - k, 0)):
        cells = (iy0 + local // k) * grid.nx + ix0 + local % k
        out.append((cells[grid.active[cells]], n))
    return out


def place(
    rng: np.random.Generator, grid: Grid, count: int, placement: str, corner_m: float
) -> NDArray[np.float64]:
    """True target positions, shape ``(count, 2)``, metres.

    ``corners``: ``ceil(count/2)`` in the north-west and the rest in the south-east corner
    square of side ``corner_m``; ``uniform``: anywhere in the area. Only active cells,
    distinct cells, positions uniform inside their cells. On a rectangle the draws are
    those of 0.1.
    """
    if placement == "uniform":
        pool = grid.active_cells
        cells = pool[rng.choice(pool.size, size=count, replace=False)]
    else:
        parts = [
            region[rng.choice(region.size, size=n, replace=False)]
            for region, n in corner_regions(grid, corner_m, count)
        ]
        cells = np.concatenate(parts)
    cells = np.asarray(cells, dtype=np.int64)
    offset = rng.random((cells.size, 2))
    ix, iy = cells % grid.nx, cells // grid.nx
    return np.column_stack([(ix + offset[:, 0]) * grid.cell_m, (iy + offset[:, 1]) * grid.cell_m])


def formation(
    grid: Grid, x: float, y: float, heading: float, count: int, kind: str = "line"
) -> NDArray[np.float64]:
    """Start poses ``(count, 3)`` of a fleet around the configured start ``(x, y)``.

    One drone is always the configured start. ``line``: N > 1 drones are spread evenly along
    the area edge nearest the configured start (at the centres of N equal segments of it),
    at the configured start's distance from that edge, all with the start heading.
    ``spread``: N drones at equal steps of arc length around the perimeter of S, inset by
    half a cell, starting from the point nearest the configured start and going
    counter-clockwise, each heading to the centre of S.
    """
    if count == 1:
        return np.array([[x, y, heading]])
    if kind == "spread":
        return _spread(grid, x, y, count)
    if kind != "line":
        raise ValueError(f"unknown formation {kind!r}")
    w, h = grid.width_m, grid.height_m
    edge = int(np.argmin([y, h - y, x, w - x]))  # south, north, west, east
    along = (np.arange(count) + 0.5) / count
    if edge < 2:
        xs, ys = along * w, np.full(count, y)
    else:
        xs, ys = np.full(count, x), along * h
    return np.column_stack([xs, ys, np.full(count, heading)])


def _spread(grid: Grid, x: float, y: float, count: int) -> NDArray[np.float64]:
    inset = 0.5 * grid.cell_m
    x0, y0 = inset, inset
    w, h = grid.width_m - 2 * inset, grid.height_m - 2 * inset
    perimeter = 2 * (w + h)

    def point(s: float) -> tuple[float, float]:
        s %= perimeter
        for length, (px, py, dx, dy) in (
            (w, (x0, y0, 1.0, 0.0)),
            (h, (x0 + w, y0, 0.0, 1.0)),
            (w, (x0 + w, y0 + h, -1.0, 0.0)),
            (h, (x0, y0 + h, 0.0, -1.0)),
        ):
            if s <= length:
                return px + dx * s, py + dy * s
            s -= length
        return x0, y0

    # arc length of the perimeter point nearest the configured start
    px, py = min(max(x, x0), x0 + w), min(max(y, y0), y0 + h)
    gaps = (py - y0, x0 + w - px, y0 + h - py, px - x0)  # south, east, north, west
    edge = int(np.argmin(gaps))
    s0 = (px - x0, w + (py - y0), w + h + (x0 + w - px), 2 * w + h + (y0 + h - py))[edge]
    cx, cy = grid.centre
    out = []
    for i in range(count):
        px, py = point(s0 + i * perimeter / count)
        out.append((px, py, math.atan2(cy - py, cx - px)))
    return np.array(out)


def jitter(
    poses: NDArray[np.float64],
    grid: Grid,
    sigma_m: float,
    sigma_rad: float,
    rng: np.random.Generator | None,
) -> NDArray[np.float64]:
    """Start poses with Gaussian jitter (SPEC §7), positions clipped into S.

    Draws ``3 N`` normals from ``rng`` in drone order, as 0.1 drew 3 for its one drone.
    """
    out = np.array(poses, dtype=np.float64)
    if rng is None or (sigma_m <= 0 and sigma_rad <= 0):
        return out
    z = rng.standard_normal((out.shape[0], 3))
    out[:, 0] = np.clip(out[:, 0] + sigma_m * z[:, 0], 0.0, grid.width_m)
    out[:, 1] = np.clip(out[:, 1] + sigma_m * z[:, 1], 0.0, grid.height_m)
    out[:, 2] = out[:, 2] + sigma_rad * z[:, 2]
    return out
