"""The return home of a drone whose endurance ends its search (SPEC §11.3).

The policy and the bound it is flown under are described in :mod:`possearch.world.endurance`.
"""

from __future__ import annotations

import numpy as np

from possearch.planning._kernels import reachable_mask
from possearch.world.airspace import kernel_args
from possearch.world.endurance import Homing
from possearch.world.grid import Grid

#: the look-ahead of the reachable rule the return keeps
REACH_STEPS = 3


def return_action(h: Homing, grid: Grid, x: float, y: float, th: float) -> int:
    """The return policy's action from ``(x, y, th)``: of the actions clear of the zones,
    those that keep a way clear of them (the reachable rule), the end pose nearest home."""
    acts, v = h.actions, h.speed
    ex, ey, eth = acts.end_poses(x, y, th, v)
    d = h.distance(ex, ey)
    clear = np.ones(len(acts), dtype=bool)
    if h.airspace is not None:
        clear = h.airspace.clear(x, y, th)
    if h.airspace is not None and clear.any():
        half, chord = acts.turn_constants(v)
        r_left, r_right = acts.orbit_radii(v)
        keep = reachable_mask(ex, ey, eth, clear, half, chord, REACH_STEPS, grid.width_m,
                              grid.height_m, r_left, r_right,
                              *kernel_args(h.airspace))  # fmt: skip
        if keep.any():
            clear = keep
    if not clear.any():  # boxed in by zones: the nearest end pose anyway
        return int(np.argmin(np.hypot(ex - h.home[0], ey - h.home[1])))
    return int(np.argmin(np.where(clear, d, np.inf)))
