"""Sensor model (SPEC §2): detection curves, interval bands, false alarms, simulated scans.

A *detection curve* is any callable that maps an array of ranges (metres) to an array of
probabilities of detection. Every curve used by possearch is cut to 0 beyond the
instrumented range ``max_range`` (SPEC §2.2); that cut is applied where curves are
evaluated (the sensing area never reaches past ``max_range``), not inside the curves.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr

from possearch.grid import Grid

Curve = Callable[[NDArray[np.float64]], NDArray[np.float64]]


def gaussian_pd(d: NDArray[np.float64], mu: float, sigma: float) -> NDArray[np.float64]:
    """Probability of detection at range ``d`` (paper eq. 18).

    ``D(d) = 1 - Phi((d - mu) / sigma)``, computed as ``Phi((mu - d) / sigma)`` which is the
    same number without the cancellation of ``1 - Phi`` in the far tail.
    """
    return ndtr((mu - np.asarray(d, dtype=np.float64)) / sigma)


@dataclass(frozen=True)
class GaussianCurve:
    """Eq. 18 with parameters ``mu_m`` (50 % range) and ``sigma_m`` (spread), metres."""

    mu_m: float
    sigma_m: float

    def __call__(self, d: NDArray[np.float64]) -> NDArray[np.float64]:
        return gaussian_pd(d, self.mu_m, self.sigma_m)


@dataclass(frozen=True)
class TableCurve:
    """A curve given as a table of (range, Pd), linearly interpolated, flat at both ends."""

    range_m: tuple[float, ...]
    pd: tuple[float, ...]

    def __call__(self, d: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.interp(np.asarray(d, dtype=np.float64), self.range_m, self.pd)


@dataclass(frozen=True)
class EnvelopeCurve:
    """Point-wise minimum (``kind='min'``) or maximum (``'max'``) of two curves (SPEC §2.1)."""

    a: Curve
    b: Curve
    kind: str

    def __call__(self, d: NDArray[np.float64]) -> NDArray[np.float64]:
        fa, fb = self.a(d), self.b(d)
        return np.minimum(fa, fb) if self.kind == "min" else np.maximum(fa, fb)


@dataclass(frozen=True)
class MidpointCurve:
    """``(D_lo(d) + D_hi(d)) / 2`` point-wise: the mismatched Bayesian model (SPEC §2.1).

    Not the curve of averaged parameters.
    """

    lo: Curve
    hi: Curve

    def __call__(self, d: NDArray[np.float64]) -> NDArray[np.float64]:
        return 0.5 * (self.lo(d) + self.hi(d))


@dataclass(frozen=True)
class Band:
    """The interval model ``D(d) in [lo(d), hi(d)]`` known to the searcher."""

    lo: Curve
    hi: Curve

    @classmethod
    def from_pair(cls, a: Curve, b: Curve) -> Band:
        """Band spanned by two curves: ``lo = min(a, b)``, ``hi = max(a, b)`` point-wise."""
        return cls(EnvelopeCurve(a, b, "min"), EnvelopeCurve(a, b, "max"))

    def bounds(self, d: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(lo(d), hi(d))``, evaluating each spanning curve once when the band has them."""
        if (
            isinstance(self.lo, EnvelopeCurve)
            and isinstance(self.hi, EnvelopeCurve)
            and (self.lo.a is self.hi.a and self.lo.b is self.hi.b)
        ):
            fa, fb = self.lo.a(d), self.lo.b(d)
            return np.minimum(fa, fb), np.maximum(fa, fb)
        return self.lo(d), self.hi(d)

    @property
    def mid(self) -> MidpointCurve:
        return MidpointCurve(self.lo, self.hi)


def range_grid(max_range_m: float, n: int = 4001) -> NDArray[np.float64]:
    """The fine grid of ranges on which curves are checked (0 .. max_range, n points)."""
    return np.linspace(0.0, max_range_m, n)


def first_outside_band(
    true: Curve, band: Band, max_range_m: float, tol: float = 1e-12
) -> float | None:
    """First range (metres) where ``true`` leaves ``[band.lo, band.hi]``, or None.

    Checked on :func:`range_grid` (SPEC §2.1: refuse a scenario whose true curve is
    outside the band, naming the distance).
    """
    d = range_grid(max_range_m)
    t, lo, hi = true(d), band.lo(d), band.hi(d)
    bad = (t < lo - tol) | (t > hi + tol)
    return float(d[np.argmax(bad)]) if bad.any() else None


def first_lo_above_hi(lo: Curve, hi: Curve, max_range_m: float) -> float | None:
    """First range where the lower curve exceeds the upper one, or None."""
    d = range_grid(max_range_m)
    bad = lo(d) > hi(d) + 1e-12
    return float(d[np.argmax(bad)]) if bad.any() else None


def is_non_increasing(curve: Curve, max_range_m: float) -> float | None:
    """First range where ``curve`` increases with range, or None (a curve must not)."""
    d = range_grid(max_range_m)
    v = curve(d)
    bad = np.diff(v) > 1e-12
    return float(d[1:][np.argmax(bad)]) if bad.any() else None


def cell_detection(pd: NDArray[np.float64], fa: float, model: str) -> NDArray[np.float64]:
    """Cell-level probability of a report from a cell that holds a target (SPEC §2.4).

    ``model="combined"``: ``1 - (1 - D)(1 - F)`` (the target is detected or a false alarm
    occurs), computed as ``D + F (1 - D)`` so that a tiny D is not lost to rounding;
    ``model="paper"``: ``D`` as written in the paper.
    """
    if model == "combined":
        return pd + fa * (1.0 - pd)
    return pd


@dataclass(frozen=True)
class SensorTruth:
    """What the simulator knows: the true curve and false-alarm rate, and the noise."""

    pd: Curve
    false_alarm: float
    max_range_m: float
    sigma_range_m: float
    sigma_bearing_rad: float
    altitude_m: float = 0.0


@dataclass(frozen=True)
class Scan:
    """One simulated scan: the measurement set and what the simulator knows about it.

    Attributes
    ----------
    fov_cells, fov_ranges : the sensing area L_k (sorted cell indices and slant ranges)
    report_cells : sorted cells of S that hold at least one report (targets and false
        alarms merged; SPEC §2.3), possibly outside L_k
    detected : bool per true target, detected in this scan
    """

    fov_cells: NDArray[np.int64]
    fov_ranges: NDArray[np.float64]
    report_cells: NDArray[np.int64]
    detected: NDArray[np.bool_]


def simulate_scan(
    rng: np.random.Generator,
    grid: Grid,
    x: float,
    y: float,
    targets: NDArray[np.float64],
    truth: SensorTruth,
) -> Scan:
    """Simulate one 360-degree scan from ``(x, y)`` (SPEC §2.2, §2.3).

    The sensing area is :meth:`Grid.disk`; see :func:`scan_in_area` for the rest.
    """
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
    """One scan from ``(x, y)`` whose sensing area (sorted cells) is already known.

    Each target within ``max_range`` is detected with probability ``truth.pd(range)``
    and reported at range ``r + N(0, sigma_r^2)``, bearing ``b + N(0, sigma_b^2)``
    (range noise on the horizontal range). Each cell of the sensing area gets a false
    alarm with probability F; its position is uniform in the cell, so its cell is that
    cell. The draws per call have a fixed shape for a given pose (``n_targets`` uniforms,
    ``2 x n_targets`` normals, ``len(fov_cells)`` uniforms, in that order), so a stream
    replays exactly.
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
    target_cells = grid.cell_of(xr[detected], yr[detected])
    fa = rng.random(fov_cells.shape[0]) < truth.false_alarm
    cells = np.concatenate([target_cells[target_cells >= 0], fov_cells[fa]])
    return Scan(fov_cells, fov_ranges, np.unique(cells), detected)
