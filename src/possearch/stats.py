"""Confidence bands over Monte Carlo runs (SPEC §7.1). A leaf module."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.special import stdtrit


def mean_band(values: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray]:
    """Per-column mean and 95 % band over rows (runs): ``mean -+ t(0.975, n-1) s/sqrt(n)``.

    With fewer than two rows the band collapses to the mean (no spread to estimate).
    """
    values = np.asarray(values, dtype=np.float64)
    n = values.shape[0]
    if n == 0:
        empty = np.full(values.shape[1:], np.nan)
        return empty, empty.copy(), empty.copy()
    mean = values.mean(axis=0)
    if n < 2:
        return mean, mean.copy(), mean.copy()
    # stdtrit is the Student-t quantile (scipy.stats.t.ppf without importing scipy.stats)
    half = stdtrit(n - 1, 0.975) * values.std(axis=0, ddof=1) / math.sqrt(n)
    return mean, mean - half, mean + half


def paired_band(a: NDArray[np.float64], b: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray]:
    """Mean and 95 % band of ``a - b`` paired over runs (same targets in row i)."""
    return mean_band(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64))


def significant(lo: float, hi: float) -> bool:
    """A band that excludes 0."""
    return lo > 0 or hi < 0


def on_time_grid(
    times: NDArray[np.float64],
    values: NDArray[np.float64],
    grid: NDArray[np.float64],
    initial: float,
) -> NDArray[np.float64]:
    """Per-run step curves resampled onto a time grid: ``(runs, steps) -> (runs, len(grid))``.

    Run r holds ``values[r, k]`` from ``times[r, k]`` until its next step (a step's result
    is known once the step is flown) and ``initial`` before its first step, so runs whose
    steps last differently (60 s or 120 s actions; fleets) are compared at equal time.
    """
    out = np.empty((times.shape[0], grid.size))
    for r in range(times.shape[0]):
        k = np.searchsorted(times[r], grid, side="right") - 1
        out[r] = np.where(k >= 0, values[r, np.maximum(k, 0)], initial)
    return out
