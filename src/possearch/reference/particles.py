"""The particle belief's science written out particle by particle: the oracle of its kernels.

Plain loops over particles, the sensing area from the NumPy :meth:`Grid.disk`, the curve
from its NumPy callable: nothing here shares code with :mod:`possearch.belief._particles`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from possearch.world.grid import Grid


def _seen(grid: Grid, pos, x: float, y: float, radius: float, alt: float):
    """Per particle: its slant range if its active cell is in the sensing area, else None."""
    fov = set(grid.disk(x, y, radius, alt)[0].tolist())
    cells = grid.active_cell_of(pos[:, 0], pos[:, 1])
    out: list[float | None] = []
    for (px, py), c in zip(pos.tolist(), cells.tolist(), strict=True):
        if c < 0 or c not in fov:
            out.append(None)
        else:
            out.append(math.sqrt((px - x) ** 2 + (py - y) ** 2 + alt * alt))
    return out, cells


def updated_weights(
    w: NDArray[np.float64],
    pos: NDArray[np.float64],
    grid: Grid,
    x: float,
    y: float,
    radius: float,
    alt: float,
    curve,
    f: float,
    model: str,
    report_cells,
) -> NDArray[np.float64]:
    """The weights after one scan from ``(x, y)`` (SPEC §12.3, eqs. 1-3 per particle): a
    report in the particle's cell multiplies by ``P(report | object here) / P(report | no
    object) = D~ / F``, no report by ``(1 - D~) / (1 - F)``."""
    ranges, cells = _seen(grid, pos, x, y, radius, alt)
    reported = set(int(c) for c in report_cells)
    out = np.array(w, dtype=np.float64)
    for i, r in enumerate(ranges):
        if r is None or out[i] == 0.0:
            continue
        d = float(curve(np.array([r]))[0]) if r <= radius else 0.0
        dt = 1.0 - (1.0 - d) * (1.0 - f) if model == "combined" else d
        if int(cells[i]) in reported:
            out[i] *= dt / f
        else:
            out[i] *= (1.0 - dt) / (1.0 - f)
    return out


def expected_detections(w, pos, grid: Grid, x: float, y: float, radius: float, alt: float,
                        curve) -> float:  # fmt: skip
    """``sum_i w_i D(r_i)`` over the particles a scan from ``(x, y)`` sees."""
    ranges, _ = _seen(grid, pos, x, y, radius, alt)
    total = 0.0
    for wi, r in zip(w, ranges, strict=True):
        if r is not None and r <= radius:
            total += float(wi) * float(curve(np.array([r]))[0])
    return total


def sequence_detections(w, positions, grid: Grid, poses, radius: float, alt: float,
                        curve) -> float:  # fmt: skip
    """``sum_i w_i (1 - prod_s (1 - D(r_is)))``, scan s from ``poses[s]`` on the particles at
    ``positions[s]``."""
    miss = np.ones(len(w))
    for pos, (x, y) in zip(positions, poses, strict=True):
        ranges, _ = _seen(grid, pos, x, y, radius, alt)
        for i, r in enumerate(ranges):
            if r is not None and r <= radius:
                miss[i] *= 1.0 - float(curve(np.array([r]))[0])
    return float(np.sum(np.asarray(w) * (1.0 - miss)))


def moving_pos(paths, scans, curve, radius: float, alt: float) -> list[float]:
    """SPEC §12.6's POS after each scan: ``(1/N) sum_i (1 - prod_s (1 - D(r_is)))``, scan s
    ``(x, y, t)`` ranging each path at ``t``."""
    n = paths.n
    miss = np.ones(n)
    out = []
    for x, y, t in scans:
        pos = paths.at(t)
        for i in range(n):
            r = math.sqrt((pos[i, 0] - x) ** 2 + (pos[i, 1] - y) ** 2 + alt * alt)
            if r <= radius:
                miss[i] *= 1.0 - float(curve(np.array([r]))[0])
        out.append(float(np.mean(1.0 - miss)))
    return out


def leeway_position(model, x0, c, e_d, e_c, right: bool, jibes, t: float) -> NDArray:
    """One object's position at ``t``, summed segment by segment between its jibes from the
    category's formula (OpenDrift's ``Leeway.update``; SPEC §12.1), the crosswind side
    flipped at each jibe."""
    from possearch.world.drift import CATEGORIES, REFERENCE_WIND_MS

    row = CATEGORIES[model.category]
    a_d, b_d = row[2], row[3]
    a_c, b_c = (row[5], row[6]) if right else (row[8], row[9])
    u = model.wind_ms
    th = math.radians(model.wind_to_deg)
    down = np.array([math.sin(th), math.cos(th)])
    rgt = np.array([math.cos(th), -math.sin(th)])
    dw = ((a_d + e_d / REFERENCE_WIND_MS) * u + b_d + e_d / 2.0) / 100.0
    cw = ((a_c + e_c / REFERENCE_WIND_MS) * u + b_c + e_c / 2.0) / 100.0
    cuts = [model.t_lkp] + sorted(float(j) for j in jibes if model.t_lkp < j < t) + [t]
    p = np.array(x0, dtype=np.float64)
    side = 1.0
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        p = p + (b - a) * (np.asarray(c) + dw * down + side * cw * rgt)
        side = -side
    return p


def updated_possibilities(pi, pos, grid: Grid, x: float, y: float, radius: float, alt: float,
                          lo_curve, hi_curve, f_lo: float, f_hi: float, model: str,
                          report_cells) -> NDArray[np.float64]:  # fmt: skip
    """SPEC §12.4's update particle by particle, normalised: each seen particle times the
    largest over the band ``[lo, hi]`` and ``[F_lo, F_hi]`` of the scan's likelihood ratio,
    found here by brute force over a grid of curves in the band and of F in its interval (the
    ratio is monotone in both, so the grid's corners hold the largest value)."""
    ranges, cells = _seen(grid, pos, x, y, radius, alt)
    reported = set(int(c) for c in report_cells)
    out = np.array(pi, dtype=np.float64)
    for i, r in enumerate(ranges):
        if r is None or out[i] == 0.0:
            continue
        lo = float(lo_curve(np.array([r]))[0]) if r <= radius else 0.0
        hi = float(hi_curve(np.array([r]))[0]) if r <= radius else 0.0
        best = 0.0
        for d in np.linspace(lo, hi, 5):
            for f in np.linspace(f_lo, f_hi, 5):
                dt = 1.0 - (1.0 - d) * (1.0 - f) if model == "combined" else d
                ratio = dt / f if int(cells[i]) in reported else (1.0 - dt) / (1.0 - f)
                best = max(best, ratio)
        out[i] *= best
    top = out.max()
    return out / top if top > 0 else out
