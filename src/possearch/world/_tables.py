"""Compiled detection curves: tables the kernels evaluate, and their one evaluator.

A curve reaches the kernels as a *form* (a NamedTuple of scalars that numba specialises
on) and its arrays ``(ta, tb)``, which travel beside it: reading an array out of a record
inside a loop over cells costs reference-count updates per cell (measured 5x slower), so
records hold no arrays.

- :class:`Hermite`: functions tabulated at nodes ``r = i h`` with exact values and slopes,
  evaluated by cubic Hermite interpolation. For eq. 18 with ``h = sigma / 500`` the error
  is at most ``h**4/384 max|D''''| <= 1.4/384 (h/sigma)**4 < 6e-14``: rounding level.
- :class:`Linear`: a user table ``(range, Pd)``, linear and flat at both ends, as
  ``np.interp``.
- :class:`Cubic`: the same interpolant as a Hermite table's first column pair, stored as
  each interval's cubic in Horner form and read with ``d * (1 / h)``: equal to the Hermite
  value within a few ulps (tested), about 1.7x faster to evaluate (the particle beliefs'
  rewards read it for every particle a candidate scan sees; ``benchmarks/drift.py``).
- :class:`Mix`: ``(1 - w) min(a, b) + w max(a, b)`` of two forms: ``w = 0`` the lower
  curve, ``1`` the upper, ``1/2`` the point-wise mid-point (SPEC §2.1), any other ``w``
  the mixture family of SPEC §10.4.

:func:`curve_value` evaluates any form and :func:`band_bounds` gives ``(lo, hi)`` of a
:class:`Mix`, both given the form's arrays. :func:`cell_probability` is the cell-level
probability of a report ``D + F (1 - D)`` (SPEC §2.4), the one compiled definition every
kernel calls.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from possearch._jit import njit, overload

#: eq. 18 is tabulated with nodes every sigma / HERMITE_NODES_PER_SIGMA
HERMITE_NODES_PER_SIGMA = 500
#: larger tables than this are refused (the scenario check bounds range / sigma)
MAX_TABLE = 4_000_000


class Hermite(NamedTuple):
    """Nodes ``r = i h``; the array has columns ``(f_0, h f_0', f_1, h f_1', ...)``."""

    h: float


class Linear(NamedTuple):
    """A table: the array's ``[:, 0]`` = ranges (increasing), ``[:, 1]`` = values."""

    points: int


class Cubic(NamedTuple):
    """Row ``i`` holds ``(c0, c1, c2, c3)`` of ``p(u) = c0 + u (c1 + u (c2 + u c3))`` on the
    interval ``[i h, (i + 1) h]``, ``u`` the position in it; ``inv_h = 1 / h``."""

    inv_h: float


#: the array that stands in for a form's missing second (or third) array
NO_ARRAY = np.zeros((1, 1))


class Mix(NamedTuple):
    """``(1 - w) min(a, b) + w max(a, b)`` point-wise; arrays ``(ta, tb)`` of a and b."""

    a: Hermite | Linear | Cubic
    b: Hermite | Linear | Cubic
    w: float


class CurveTable(NamedTuple):
    """A curve's compiled form and its arrays (``tb`` is :data:`NO_ARRAY` unless a Mix)."""

    form: Hermite | Linear | Cubic | Mix
    ta: NDArray[np.float64]
    tb: NDArray[np.float64]


def hermite_table(
    functions: Sequence[Callable[[NDArray[np.float64]], tuple[NDArray, NDArray]]],
    h: float,
    max_range_m: float,
) -> tuple[Hermite, NDArray[np.float64]]:
    """Tabulate ``functions`` (each returns exact values and slopes at ``r``) on one grid.

    Nodes from 0 to past ``max_range_m``; raises OverflowError past :data:`MAX_TABLE`.
    """
    n = int(math.ceil(max_range_m / h)) + 2
    if n > MAX_TABLE:
        raise OverflowError(f"a table of {n} nodes is too large")
    r = np.arange(n, dtype=np.float64) * h
    table = np.empty((n, 2 * len(functions)))
    for j, fn in enumerate(functions):
        value, slope = fn(r)
        table[:, 2 * j] = value
        table[:, 2 * j + 1] = slope * h
    return Hermite(h), table


def hermite_at_midnodes(t: NDArray[np.float64], col: int) -> NDArray[np.float64]:
    """The interpolant of column pair ``col`` at every mid-node (where it errs most)."""
    # at u = 1/2 the basis is (1/2, 1/8, 1/2, -1/8)
    return 0.5 * (t[:-1, col] + t[1:, col]) + 0.125 * (t[:-1, col + 1] - t[1:, col + 1])


def cubic_table(h: float, table: NDArray[np.float64]) -> tuple[Cubic, NDArray[np.float64]]:
    """The :class:`Cubic` of a Hermite table's first column pair (nodes every ``h``)."""
    f0, m0, f1, m1 = table[:-1, 0], table[:-1, 1], table[1:, 0], table[1:, 1]
    c2 = -3.0 * f0 - 2.0 * m0 + 3.0 * f1 - m1
    c3 = 2.0 * f0 + m0 - 2.0 * f1 + m1
    return Cubic(1.0 / h), np.ascontiguousarray(np.column_stack([f0, m0, c2, c3]))


def fast_table(table: CurveTable) -> CurveTable:
    """``table`` with each Hermite part as its :class:`Cubic` (a Linear part unchanged): the
    form the particle beliefs' rewards read."""

    def one(form, t):
        if isinstance(form, Hermite):
            return cubic_table(form.h, t)
        return form, t

    if isinstance(table.form, Mix):
        fa, ta = one(table.form.a, table.ta)
        fb, tb = one(table.form.b, table.tb)
        return CurveTable(Mix(fa, fb, table.form.w), ta, tb)
    form, ta = one(table.form, table.ta)
    return CurveTable(form, ta, table.tb)


def lower_part(table: CurveTable, range_m: float) -> CurveTable:
    """A lower envelope (a :class:`Mix` of two :class:`Cubic` parts with ``w = 0``) whose one
    part lies below the other on the whole of ``[0, range_m]`` by more than rounding: that part
    alone, which reads the same values to the last bit (there ``min(a, b)`` is ``a``, and
    ``(1 - 0) a + 0 b`` is ``a``) at half the cost. Otherwise ``table`` unchanged.

    The check is rigorous: both interpolants are sampled every eighth of the finer table's
    step, and between two samples the gap ``b - a`` moves by at most the sum of the parts'
    slope bounds (``(|c1| + 2|c2| + 3|c3|) / h`` over the intervals the two samples touch)
    times the step; the gap must stay above 1e-12 (rounding of a cubic is ~1e-16)."""
    f = table.form
    if not (isinstance(f, Mix) and f.w == 0.0 and isinstance(f.a, Cubic)
            and isinstance(f.b, Cubic)):  # fmt: skip
        return table
    step = min(1.0 / f.a.inv_h, 1.0 / f.b.inv_h) / 8.0
    n = int(math.ceil(range_m / step)) + 1
    if not 1 < n <= 2 * MAX_TABLE:
        return table
    d = np.minimum(np.arange(n) * step, range_m)
    va, sa = _cubic_and_slope(f.a.inv_h, table.ta, d)
    vb, sb = _cubic_and_slope(f.b.inv_h, table.tb, d)
    slope = np.maximum(sa[:-1], sa[1:]) + np.maximum(sb[:-1], sb[1:])
    for lower, gap, t in ((f.a, vb - va, table.ta), (f.b, va - vb, table.tb)):
        worst = 0.5 * (gap[:-1] + gap[1:] - slope * np.diff(d))
        if float(np.min(worst)) > 1e-12:
            return CurveTable(lower, t, NO_ARRAY)
    return table


def _cubic_and_slope(inv_h: float, t: NDArray[np.float64], d: NDArray[np.float64]):
    """A :class:`Cubic`'s values at ``d`` (as :func:`cubic_value`) and a bound on its slope
    (per metre) over the interval each ``d`` falls in (0 beyond the last node)."""
    x = d * inv_h
    i = np.minimum(x.astype(np.int64), t.shape[0] - 1)
    u = np.minimum(x - i, 1.0)
    c = t[i]
    value = ((c[:, 3] * u + c[:, 2]) * u + c[:, 1]) * u + c[:, 0]
    bound = (np.abs(c[:, 1]) + 2.0 * np.abs(c[:, 2]) + 3.0 * np.abs(c[:, 3])) * inv_h
    return value, np.where(x >= t.shape[0], 0.0, bound)


@njit(cache=True)
def cubic_value(inv_h, t, d):
    """A :class:`Cubic` at range ``d`` (clamped at the last node, as the Hermite form)."""
    x = d * inv_h
    i = min(int(x), t.shape[0] - 1)
    u = min(x - i, 1.0)
    return ((t[i, 3] * u + t[i, 2]) * u + t[i, 1]) * u + t[i, 0]


@njit(cache=True)
def hermite_basis(h, n, d):
    """Node index and the four cubic Hermite weights at range ``d`` (clamped at the end)."""
    x = d / h
    i = min(int(x), n - 2)
    u = min(x - i, 1.0)  # beyond the last node: u = 1, the last node's value
    u2 = u * u
    u3 = u2 * u
    return i, 2.0 * u3 - 3.0 * u2 + 1.0, u3 - 2.0 * u2 + u, 3.0 * u2 - 2.0 * u3, u3 - u2


@njit(cache=True)
def hermite_column(t, i, b0, b1, b2, b3, col):
    """The interpolant of column pair ``col`` with the weights of :func:`hermite_basis`."""
    return b0 * t[i, col] + b1 * t[i, col + 1] + b2 * t[i + 1, col] + b3 * t[i + 1, col + 1]


@njit(cache=True)
def linear_value(t, d):
    """``np.interp(d, t[:, 0], t[:, 1])`` for one scalar (flat beyond both ends)."""
    n = t.shape[0]
    if d <= t[0, 0]:
        return t[0, 1]
    if d >= t[n - 1, 0]:
        return t[n - 1, 1]
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if t[mid, 0] <= d:
            lo = mid
        else:
            hi = mid
    w = (d - t[lo, 0]) / (t[hi, 0] - t[lo, 0])
    return t[lo, 1] + w * (t[hi, 1] - t[lo, 1])


def curve_value(form, ta, tb, d):  # pragma: no cover - replaced by the overload
    """The value of a curve form at range ``d``, given its arrays (compiled only)."""
    raise NotImplementedError


def band_bounds(form, ta, tb, d):  # pragma: no cover - replaced by the overload
    """``(min(a, b), max(a, b))`` of a :class:`Mix` at range ``d`` (compiled only)."""
    raise NotImplementedError


def _is(tp, cls) -> bool:
    return getattr(tp, "instance_class", None) is cls


@njit(cache=True)
def hermite_value(h, t, d):
    """The first column pair of a Hermite table at range ``d``."""
    i, b0, b1, b2, b3 = hermite_basis(h, t.shape[0], d)
    return hermite_column(t, i, b0, b1, b2, b3, 0)


def single_value(form, t, d):  # pragma: no cover - replaced by the overload
    raise NotImplementedError


@overload(single_value, inline="always")
def _single_value(form, t, d):
    if _is(form, Hermite):
        return lambda form, t, d: hermite_value(form.h, t, d)
    if _is(form, Linear):
        return lambda form, t, d: linear_value(t, d)
    if _is(form, Cubic):
        return lambda form, t, d: cubic_value(form.inv_h, t, d)
    return None


@overload(curve_value, inline="always")
def _curve_value(form, ta, tb, d):
    if _is(form, Hermite) or _is(form, Linear) or _is(form, Cubic):
        return lambda form, ta, tb, d: single_value(form, ta, d)
    if _is(form, Mix):

        def mix(form, ta, tb, d):
            lo, hi = band_bounds(form, ta, tb, d)
            return (1.0 - form.w) * lo + form.w * hi

        return mix
    return None


@overload(band_bounds, inline="always")
def _band_bounds(form, ta, tb, d):
    if _is(form, Mix):

        def bounds(form, ta, tb, d):
            a = single_value(form.a, ta, d)
            b = single_value(form.b, tb, d)
            return min(a, b), max(a, b)

        return bounds
    return None


@njit(cache=True)
def cell_probability(d, f):
    """Probability of a report from a cell with a target: ``1 - (1 - D)(1 - F)`` (§2.4).

    Written ``D + F (1 - D)`` so that a tiny D is not lost to rounding.
    """
    return d + f * (1.0 - d)
