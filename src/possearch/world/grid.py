"""The search area S: a rectangle of square cells with an active mask (SPEC §1, §10.3).

Cells are numbered row-major from the south-west corner: cell ``n = iy * nx + ix``
has its centre at ``((ix + 0.5) * s, (iy + 0.5) * s)``. Only *active* cells are searched:
they alone enter a sensing area, hold targets, count in the information measure and
appear in estimates. A rectangle is the all-active mask.

The sensing-area functions here are the NumPy reference; the compiled production twin is
:mod:`possearch.world._geometry`, which gathers the same cells in the same order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from possearch.world._geometry import GridForm


@dataclass(frozen=True, eq=False)
class Grid:
    """An area of ``nx * ny`` square cells of side ``cell_m`` metres.

    ``mask``: boolean ``(ny, nx)`` array of active cells (row 0 southern), or None for the
    all-active rectangle.
    """

    nx: int
    ny: int
    cell_m: float
    mask: NDArray[np.bool_] | None = field(default=None, repr=False)

    @property
    def n_cells(self) -> int:
        return self.nx * self.ny

    @cached_property
    def active(self) -> NDArray[np.bool_]:
        """Active flag of every cell, flat, read-only."""
        if self.mask is None:
            a = np.ones(self.n_cells, dtype=bool)
        else:
            a = np.ascontiguousarray(self.mask, dtype=bool).reshape(-1).copy()
        a.flags.writeable = False
        return a

    @cached_property
    def active_cells(self) -> NDArray[np.int64]:
        """Flat indices of the active cells, increasing."""
        return np.nonzero(self.active)[0].astype(np.int64)

    @property
    def n_active(self) -> int:
        return int(self.active_cells.size)

    @property
    def width_m(self) -> float:
        return self.nx * self.cell_m

    @property
    def height_m(self) -> float:
        return self.ny * self.cell_m

    @property
    def centre(self) -> tuple[float, float]:
        return (0.5 * self.width_m, 0.5 * self.height_m)

    @cached_property
    def form(self) -> GridForm:
        """The record the compiled kernels take."""
        return GridForm(self.nx, self.ny, float(self.cell_m), self.active)

    @cached_property
    def centres(self) -> NDArray[np.float64]:
        """Cell centres, shape ``(n_cells, 2)``, metres. Built once; only figures use it."""
        ix, iy = np.meshgrid(np.arange(self.nx), np.arange(self.ny))
        return np.column_stack([(ix.ravel() + 0.5) * self.cell_m, (iy.ravel() + 0.5) * self.cell_m])

    def cell_centre(self, cells: NDArray[np.int64]) -> NDArray[np.float64]:
        """Centres of the given flat cell indices, shape ``(len(cells), 2)``."""
        cells = np.asarray(cells, dtype=np.int64)
        ix = cells % self.nx
        iy = cells // self.nx
        return np.column_stack([(ix + 0.5) * self.cell_m, (iy + 0.5) * self.cell_m])

    def contains(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.bool_]:
        """True where the point lies in the closed rectangle S."""
        return (x >= 0.0) & (x <= self.width_m) & (y >= 0.0) & (y <= self.height_m)

    def cell_of(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.int64]:
        """Flat index of the cell that holds each point, or -1 for points outside S.

        A point on the far (east or north) edge belongs to the last cell.
        """
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        inside = self.contains(x, y)
        ix = np.minimum(np.floor(x / self.cell_m), self.nx - 1)
        iy = np.minimum(np.floor(y / self.cell_m), self.ny - 1)
        cells = np.where(inside, iy * self.nx + ix, -1.0)
        return cells.astype(np.int64)

    def active_cell_of(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.int64]:
        """:meth:`cell_of`, with -1 also for points in inactive cells (reports dropped)."""
        cells = self.cell_of(x, y)
        ok = cells >= 0
        ok[ok] = self.active[cells[ok]]
        return np.where(ok, cells, -1)

    def box_side(self, radius_m: float) -> int:
        """Side, in cells, of the square box that holds every disk of ``radius_m``."""
        return 2 * math.ceil(radius_m / self.cell_m) + 2

    def disks(
        self,
        x: NDArray[np.float64],
        y: NDArray[np.float64],
        radius_m: float,
        altitude_m: float = 0.0,
    ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.bool_]]:
        """Sensing areas of several poses at once (SPEC §2.2, §10.3).

        The sensing area of a pose is the set of active cells whose centre lies within
        ``radius_m`` of it (slant range ``sqrt(d**2 + h**2)`` when ``altitude_m`` is set).

        Parameters
        ----------
        x, y : arrays of shape (A,)
            Drone positions in metres.

        Returns
        -------
        cells : int64 array (A, K)
            Flat cell index for each slot of the bounding box (K <= B*B cells).
        ranges : float64 array (A, K)
            Slant range from the pose to the cell centre, metres.
        valid : bool array (A, K)
            True for the slots that are active cells inside the sensing area.
        """
        x = np.atleast_1d(np.asarray(x, dtype=np.float64))
        y = np.atleast_1d(np.asarray(y, dtype=np.float64))
        side = self.box_side(radius_m)
        half = side // 2
        s = self.cell_m
        # A box of cells around each pose, shifted (not cut) to lie inside the grid: every
        # cell of S that the disk can hold is still in it, and a disk wider than S costs S.
        sx, sy = min(side, self.nx), min(side, self.ny)
        ix0 = np.clip(np.floor(x / s - 0.5).astype(np.int64) - half + 1, 0, self.nx - sx)
        iy0 = np.clip(np.floor(y / s - 0.5).astype(np.int64) - half + 1, 0, self.ny - sy)
        ix = ix0[:, None, None] + np.arange(sx, dtype=np.int64)[None, None, :]  # (A, 1, sx)
        iy = iy0[:, None, None] + np.arange(sy, dtype=np.int64)[None, :, None]  # (A, sy, 1)
        dx = (ix + 0.5) * s - x[:, None, None]
        dy = (iy + 0.5) * s - y[:, None, None]
        ranges = np.sqrt(dx * dx + dy * dy + altitude_m * altitude_m)
        cells = np.broadcast_to(iy * self.nx + ix, ranges.shape)
        valid = (ranges <= radius_m) & self.active[cells]
        a = x.shape[0]
        return (
            cells.reshape(a, sx * sy),
            ranges.reshape(a, sx * sy),
            valid.reshape(a, sx * sy),
        )

    def disk(
        self, x: float, y: float, radius_m: float, altitude_m: float = 0.0
    ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Sensing area of one pose: sorted flat cell indices and their slant ranges."""
        cells, ranges, valid = self.disks(np.array([x]), np.array([y]), radius_m, altitude_m)
        c = cells[0][valid[0]]
        r = ranges[0][valid[0]]
        order = np.argsort(c, kind="stable")
        return c[order], r[order]
