"""Compiled kernels (numba) for the per-step hot paths: rewards of all actions, updates.

These are the same equations as :mod:`possearch.belief` (which stays the reference and
the fallback), written as loops over the cells of each sensing area so that one call
scores every action of a step without building intermediate arrays. They are used when
the detection curves are ones the kernels know (eq. 18 or tables, their band edges and
mid-point); any other callable runs on the NumPy path. Tests check that both paths give
the same rewards, maps and trajectories.

Curves are passed as a *curve pair* ``(tab_a, h_a, nodes_a, tab_b, h_b, nodes_b, mode)``:
each curve is eq. 18 tabulated for cubic Hermite interpolation to rounding level
(``tab = None``, see :func:`hermite_table`) or a user table (``tab``, linear as
``np.interp``),
and ``mode`` says how the pair makes the curve: 0 = a alone, 1 = min(a, b), 2 = max(a, b),
3 = (min + max) / 2. For the possibilistic maps the pair gives the band (min, max).

Each reward kernel gathers a sensing area with :func:`_gather` and then sums its own per-cell
gain in a plain loop. Passing the gain as a function argument (or closing over it) instead
was measured 1.6x slower, because numba does not inline such calls, and it is not cached
across processes, so every worker would compile it again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from possearch.sensor import Curve, EnvelopeCurve, GaussianCurve, MidpointCurve, TableCurve

EMPTY = np.zeros(1)


#: a Gaussian curve is tabulated with nodes every sigma / HERMITE_NODES_PER_SIGMA
HERMITE_NODES_PER_SIGMA = 500
#: larger tables than this are not built (the NumPy path is used instead)
MAX_TABLE = 4_000_000


def _normal_pdf(z: np.ndarray) -> np.ndarray:
    return np.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi)


def hermite_table(curve: GaussianCurve, max_range_m: float) -> tuple[float, np.ndarray]:
    """Nodes of eq. 18 for cubic Hermite interpolation: step h and rows (D, h dD/dd).

    Values and slopes are exact (``ndtr`` and the normal density), so the interpolant's
    error is at most h**4/384 * max|D''''| <= 1.4/384 * (h/sigma)**4 < 6e-14 for
    h = sigma/500: the kernels evaluate eq. 18 to rounding level, faster than ``erfc``.
    """
    from scipy.special import ndtr

    h = curve.sigma_m / HERMITE_NODES_PER_SIGMA
    n = int(math.ceil(max_range_m / h)) + 2
    if n > MAX_TABLE:
        raise OverflowError("table too large")
    r = np.arange(n) * h
    z = (curve.mu_m - r) / curve.sigma_m
    table = np.empty((n, 2))
    table[:, 0] = ndtr(z)
    table[:, 1] = -_normal_pdf(z) / curve.sigma_m * h
    return h, table


@dataclass(frozen=True)
class CurvePair:
    """Kernel form of a curve or a pair of curves (see the module docstring)."""

    tab_a: np.ndarray | None  # None: eq. 18 tabulated in (ha, ta); else a user table
    ha: float
    ta: np.ndarray
    tab_b: np.ndarray | None
    hb: float
    tb: np.ndarray
    mode: int

    def args(self) -> tuple:
        return (self.tab_a, self.ha, self.ta, self.tab_b, self.hb, self.tb, self.mode)


def _single(c: Curve, max_range_m: float) -> tuple[np.ndarray | None, float, np.ndarray] | None:
    if isinstance(c, GaussianCurve):
        try:
            h, table = hermite_table(c, max_range_m)
        except OverflowError:
            return None
        return None, h, table
    if isinstance(c, TableCurve):
        t = np.column_stack([np.asarray(c.range_m, float), np.asarray(c.pd, float)])
        return t, 1.0, np.zeros((2, 2))
    return None


@lru_cache(maxsize=64)
def curve_pair(c: Curve, max_range_m: float) -> CurvePair | None:
    """The kernel form of a curve, or None when the kernels do not know it.

    Cached: missions of one experiment share their tables (curves are frozen values).
    """
    s = _single(c, max_range_m)
    if s is not None:
        return CurvePair(*s, *s, 0)
    if isinstance(c, EnvelopeCurve):
        a, b = _single(c.a, max_range_m), _single(c.b, max_range_m)
        if a is None or b is None:
            return None
        return CurvePair(*a, *b, 1 if c.kind == "min" else 2)
    if (
        isinstance(c, MidpointCurve)
        and isinstance(c.lo, EnvelopeCurve)
        and isinstance(c.hi, EnvelopeCurve)
        and c.lo.a is c.hi.a
        and c.lo.b is c.hi.b
    ):
        a, b = _single(c.lo.a, max_range_m), _single(c.lo.b, max_range_m)
        if a is None or b is None:
            return None
        return CurvePair(*a, *b, 3)
    return None


@njit(cache=True)
def _interp(t, d):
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


@njit(cache=True, inline="always")
def _curve(tab, h, t, d):
    # ``tab is None`` is resolved when numba compiles (branch pruning on the argument's
    # type), so a kernel for Gaussian curves carries no table-lookup code and vice versa
    if tab is None:
        # cubic Hermite on exact nodes of eq. 18 (see hermite_table)
        x = d / h
        i = int(x)
        if i >= t.shape[0] - 1:
            return t[t.shape[0] - 1, 0]
        u = x - i
        u2 = u * u
        u3 = u2 * u
        return (
            (2.0 * u3 - 3.0 * u2 + 1.0) * t[i, 0]
            + (u3 - 2.0 * u2 + u) * t[i, 1]
            + (3.0 * u2 - 2.0 * u3) * t[i + 1, 0]
            + (u3 - u2) * t[i + 1, 1]
        )
    return _interp(tab, d)


@njit(cache=True, inline="always")
def _pair(ka, ha, ta, kb, hb, tb, mode, d):
    """(value, lo, hi) of a curve pair at range d."""
    a = _curve(ka, ha, ta, d)
    if mode == 0:
        return a, a, a
    b = _curve(kb, hb, tb, d)
    lo = min(a, b)
    hi = max(a, b)
    if mode == 1:
        return lo, lo, hi
    if mode == 2:
        return hi, lo, hi
    return 0.5 * (lo + hi), lo, hi


@njit(cache=True, inline="always")
def _h(p):
    """Binary entropy in bits, 0 log 0 = 0 (eq. 1)."""
    r = 0.0
    if p > 0.0:
        r -= p * math.log2(p)
    q = 1.0 - p
    if q > 0.0:
        r -= q * math.log2(q)
    return r


@njit(cache=True, inline="always")
def _bayes_post(p, report, d, f):
    """Eqs. 2-3; returns (posterior, impossible)."""
    if report:
        num = d * p
        den = num + f * (1.0 - p)
    else:
        num = (1.0 - d) * p
        den = num + (1.0 - f) * (1.0 - p)
    if den <= 0.0:
        return p, True
    return num / den, False


@njit(cache=True, inline="always")
def _poss_post(pi1, pi0, report, d1, d0, f1, f0):
    """Eqs. 10-13; returns (Pi1', Pi0', impossible)."""
    if report:
        a1 = d1 * pi1
        a0 = f1 * pi0
    else:
        a1 = d0 * pi1
        a0 = f0 * pi0
    m = max(a1, a0)
    if m <= 0.0:
        return pi1, pi0, True
    return a1 / m, a0 / m, False


@njit(cache=True, inline="always")
def _x10(lo, hi):
    """Eqs. 8-9: possibilities of a report and of no report from [lo, hi]."""
    m = max(1.0 - lo, hi)
    return hi / m, (1.0 - lo) / m


@njit(cache=True, inline="always")
def _bayes_gain(p, d, f, hf, zeta, exact):
    """Expected entropy decrease of one cell (eq. 4 summand).

    Exact mode uses the mutual-information identity ``h(P) - E[h(P')] = I(X; Z) =
    h(q) - P h(D) - (1 - P) h(F)`` with ``q = D P + F (1 - P)`` - the same number as the
    posterior form of :func:`possearch.belief.expected_entropy`, with two logarithms and
    no division.
    """
    if exact:
        q = d * p + f * (1.0 - p)
        return _h(q) - p * _h(d) - (1.0 - p) * hf
    pnew, _ = _bayes_post(p, p > zeta, d, f)
    return _h(p) - _h(pnew)


@njit(cache=True, inline="always")
def _poss_gain(pi1, pi0, lo, hi, f1, f0, zeta):
    """Decrease of ``1 - |Pi1 - Pi0|`` under the hypothesised measurement (eq. 17 summand).

    With ``M = max(1 - lo, hi)``, ``D1 = hi/M`` and ``D0 = (1 - lo)/M``; scaling both
    factors of eqs. 10-13 by ``M`` leaves the normalised result unchanged, and after
    normalisation ``|Pi1' - Pi0'| = 1 - min/max`` of the two factors: one division.
    """
    m = max(1.0 - lo, hi)
    if (pi1 - pi0) > zeta:
        a1 = hi * pi1
        a0 = m * f1 * pi0
    else:
        a1 = (1.0 - lo) * pi1
        a0 = m * f0 * pi0
    top = max(a1, a0)
    if top <= 0.0:
        return 0.0
    return (1.0 - min(a1, a0) / top) - abs(pi1 - pi0)


@njit(cache=True)
def bayes_rewards(
    ex,
    ey,
    admissible,
    nx,
    ny,
    s,
    radius,
    alt,
    state,
    ka,
    ha,
    ta,
    kb,
    hb,
    tb,
    mode,
    fa,
    combined,
    zeta,
    exact,
):
    """Summed gains (divide by n_c for the reward) of a single scan at each end pose, Bayes.

    The sensing area is the cells whose centre is within ``radius`` (slant), found in the
    same bounding box as :meth:`possearch.grid.Grid.disks` so the cell sets agree exactly.
    """
    n = ex.shape[0]
    out = np.zeros(n)
    hf = _h(fa)
    cells, ranges = _buffers(nx, ny, s, radius)
    for a in range(n):
        if not admissible[a]:
            continue
        m = _gather(ex[a], ey[a], nx, ny, s, radius, alt, cells, ranges)
        total = 0.0
        for j in range(m):
            r = ranges[j]
            c = cells[j]
            d, _, _ = _pair(ka, ha, ta, kb, hb, tb, mode, r)
            if combined:
                d = d + fa * (1.0 - d)
            total += _bayes_gain(state[0, c], d, fa, hf, zeta, exact)
        out[a] = total
    return out


@njit(cache=True)
def poss_rewards(
    ex,
    ey,
    admissible,
    nx,
    ny,
    s,
    radius,
    alt,
    state,
    ka,
    ha,
    ta,
    kb,
    hb,
    tb,
    fa_lo,
    fa_hi,
    f1,
    f0,
    combined,
    zeta,
):
    """Summed gains of a single scan at each end pose, possibilistic maps."""
    n = ex.shape[0]
    out = np.zeros(n)
    cells, ranges = _buffers(nx, ny, s, radius)
    for a in range(n):
        if not admissible[a]:
            continue
        m = _gather(ex[a], ey[a], nx, ny, s, radius, alt, cells, ranges)
        total = 0.0
        for j in range(m):
            r = ranges[j]
            c = cells[j]
            _, lo, hi = _pair(ka, ha, ta, kb, hb, tb, 1, r)
            if combined:
                lo = lo + fa_lo * (1.0 - lo)
                hi = hi + fa_hi * (1.0 - hi)
            total += _poss_gain(state[0, c], state[1, c], lo, hi, f1, f0, zeta)
        out[a] = total
    return out


@njit(cache=True, inline="always")
def _buffers(nx, ny, s, radius):
    """Scratch arrays that can hold the cells and ranges of any one sensing area."""
    _, _, sx, sy = _box(0.0, 0.0, nx, ny, s, radius)
    return np.empty(sx * sy, dtype=np.int64), np.empty(sx * sy)


@njit(cache=True, inline="always")
def _gather(x, y, nx, ny, s, radius, alt, cells, ranges):
    """Write the sensing area of ``(x, y)`` into ``cells``/``ranges``; return its size.

    Cells come in row-major order (the order :meth:`Grid.disks` and the sums use), from the
    same bounding box, so the cell set agrees exactly. Gathering first and summing in a
    second loop lets the processor overlap the gains of consecutive cells.
    """
    ix0, iy0, sx, sy = _box(x, y, nx, ny, s, radius)
    m = 0
    for oy in range(sy):
        iy = iy0 + oy
        dy = (iy + 0.5) * s - y
        row = iy * nx
        for ox in range(sx):
            ix = ix0 + ox
            dx = (ix + 0.5) * s - x
            r = math.sqrt(dx * dx + dy * dy + alt * alt)
            if r <= radius:
                cells[m] = row + ix
                ranges[m] = r
                m += 1
    return m


@njit(cache=True, inline="always")
def _box(x, y, nx, ny, s, radius):
    """The bounding box of :meth:`possearch.grid.Grid.disks`: origin and sides, in cells."""
    half = int(math.ceil(radius / s)) + 1
    side = 2 * half
    sx = min(side, nx)
    sy = min(side, ny)
    ix0 = min(max(int(math.floor(x / s - 0.5)) - half + 1, 0), nx - sx)
    iy0 = min(max(int(math.floor(y / s - 0.5)) - half + 1, 0), ny - sy)
    return ix0, iy0, sx, sy


@njit(cache=True)
def apply_scan(
    cells,
    ranges,
    reported,
    state,
    est,
    kind,
    ka,
    ha,
    ta,
    kb,
    hb,
    tb,
    mode,
    fa,
    fa_lo,
    fa_hi,
    f1,
    f0,
    combined,
    tau,
):
    """Update the cells of one sensing area in place (eqs. 2-3 or 10-13).

    Returns (change of the uncertainty sum, impossible count, flipped cells, their new
    estimate flags); ``est`` is updated in place.
    """
    n = cells.shape[0]
    du = 0.0
    imp = 0
    flipped = np.empty(n, dtype=np.int64)
    now = np.empty(n, dtype=np.bool_)
    nf = 0
    for j in range(n):
        c = cells[j]
        val, lo, hi = _pair(ka, ha, ta, kb, hb, tb, mode, ranges[j])
        if kind == 0:
            d = val
            if combined:
                d = d + fa * (1.0 - d)
            p = state[0, c]
            pn, bad = _bayes_post(p, reported[j], d, fa)
            du += _h(pn) - _h(p)
            state[0, c] = pn
            e = pn > tau
        else:
            if combined:
                lo = lo + fa_lo * (1.0 - lo)
                hi = hi + fa_hi * (1.0 - hi)
            d1, d0 = _x10(lo, hi)
            pi1 = state[0, c]
            pi0 = state[1, c]
            n1, n0, bad = _poss_post(pi1, pi0, reported[j], d1, d0, f1, f0)
            du += abs(pi1 - pi0) - abs(n1 - n0)
            state[0, c] = n1
            state[1, c] = n0
            e = (n1 - n0) > tau
        if bad:
            imp += 1
        if e != est[c]:
            est[c] = e
            flipped[nf] = c
            now[nf] = e
            nf += 1
    return du, imp, flipped[:nf], now[:nf]


@njit(cache=True)
def mark_reports(cells, report_cells):
    """True where ``cells[j]`` is in ``report_cells`` (both sorted, distinct): a merge."""
    out = np.zeros(cells.shape[0], dtype=np.bool_)
    j = 0
    for i in range(cells.shape[0]):
        while j < report_cells.shape[0] and report_cells[j] < cells[i]:
            j += 1
        if j < report_cells.shape[0] and report_cells[j] == cells[i]:
            out[i] = True
    return out


@njit(cache=True)
def disk(x, y, nx, ny, s, radius, alt):
    """Sorted cells of the sensing area of one pose and their slant ranges."""
    cells, ranges = _buffers(nx, ny, s, radius)
    m = _gather(x, y, nx, ny, s, radius, alt, cells, ranges)
    return cells[:m], ranges[:m]


@njit(cache=True)
def ospa_costs(x, y, cutoff, order):
    """``min(c, |x_i - y_j|)**p`` for all pairs, and which rows/columns have any entry < c**p."""
    m = x.shape[0]
    n = y.shape[0]
    cost = np.empty((m, n))
    cp = cutoff**order
    near_r = np.zeros(m, dtype=np.bool_)
    near_c = np.zeros(n, dtype=np.bool_)
    for i in range(m):
        for j in range(n):
            dx = x[i, 0] - y[j, 0]
            dy = x[i, 1] - y[j, 1]
            d = min(cutoff, math.sqrt(dx * dx + dy * dy))
            v = d if order == 1.0 else d**order
            cost[i, j] = v
            if v < cp:
                near_r[i] = True
                near_c[j] = True
    return cost, near_r, near_c


@lru_cache(maxsize=64)
def bayes_table(
    pd, fa: float, combined: bool, max_range_m: float
) -> tuple[float, np.ndarray] | None:
    """Hermite nodes of the cell-level Pd ``d(r)`` and of its entropy ``h(d(r))``, or None.

    For Bayes the reward needs, per cell, ``d`` and ``h(d)`` at the cell's range; both are
    smooth functions of range when the curve is eq. 18, the mid-point of two eq. 18
    curves, or an envelope of two that do not cross. Nodes carry exact values and slopes;
    the table is accepted only if the interpolant matches the exact functions at every
    mid-node (where cubic Hermite errs most) within 1e-13, else a finer step is tried,
    else None (the kernels then evaluate the curves directly).
    """

    parts = _smooth_parts(pd, max_range_m)
    if parts is None:
        return None
    weights, curves = parts
    sigma = min(c.sigma_m for c in curves)
    f = fa if combined else 0.0

    def exact(r):
        dd = sum(w * ndtr_((c.mu_m - r) / c.sigma_m) for w, c in zip(weights, curves, strict=True))
        ds = sum(
            -w * _normal_pdf((c.mu_m - r) / c.sigma_m) / c.sigma_m
            for w, c in zip(weights, curves, strict=True)
        )
        d = dd + f * (1.0 - dd)
        slope = (1.0 - f) * ds
        with np.errstate(divide="ignore", invalid="ignore"):
            e = -(
                np.where(d > 0, d * np.log2(np.where(d > 0, d, 1.0)), 0.0)
                + np.where(d < 1, (1 - d) * np.log2(np.where(d < 1, 1 - d, 1.0)), 0.0)
            )
            de = (
                np.where(
                    (d > 0) & (d < 1),
                    np.log2(np.where(d < 1, 1 - d, 1.0) / np.where(d > 0, d, 1.0)),
                    0.0,
                )
                * slope
            )
        return d, slope, e, de

    for per_sigma in (HERMITE_NODES_PER_SIGMA, 2 * HERMITE_NODES_PER_SIGMA):
        h = sigma / per_sigma
        n = int(math.ceil(max_range_m / h)) + 2
        if n > MAX_TABLE:
            return None
        r = np.arange(n) * h
        d, sd, e, de = exact(r)
        table = np.column_stack([d, sd * h, e, de * h])
        mid = r[:-1] + 0.5 * h
        dm, _, em, _ = exact(mid)
        got = _hermite_mid(table)
        if np.max(np.abs(got[:, 0] - dm)) < 1e-13 and np.max(np.abs(got[:, 1] - em)) < 1e-13:
            return h, table
    return None


def ndtr_(z):
    from scipy.special import ndtr

    return ndtr(z)


def _hermite_mid(t: np.ndarray) -> np.ndarray:
    """Cubic Hermite interpolants of columns (0, 1) and (2, 3) at every mid-node."""
    # at u = 1/2 the basis is (1/2, 1/8, 1/2, -1/8)
    a = 0.5 * (t[:-1, 0] + t[1:, 0]) + 0.125 * (t[:-1, 1] - t[1:, 1])
    b = 0.5 * (t[:-1, 2] + t[1:, 2]) + 0.125 * (t[:-1, 3] - t[1:, 3])
    return np.column_stack([a, b])


def _smooth_parts(pd, max_range_m: float):
    """``pd`` as a weighted sum of eq. 18 curves, when it is smooth; else None."""
    if isinstance(pd, GaussianCurve):
        return (1.0,), (pd,)
    if isinstance(pd, MidpointCurve) and isinstance(pd.lo, EnvelopeCurve):
        a, b = pd.lo.a, pd.lo.b
        if isinstance(a, GaussianCurve) and isinstance(b, GaussianCurve):
            return (0.5, 0.5), (a, b)  # (min + max)/2 = (a + b)/2: smooth
        return None
    if isinstance(pd, EnvelopeCurve):
        a, b = pd.a, pd.b
        if not (isinstance(a, GaussianCurve) and isinstance(b, GaussianCurve)):
            return None
        r = np.linspace(0.0, max_range_m, 20001)
        diff = a(r) - b(r)
        if np.all(diff < 0) or np.all(diff > 0):  # no crossing: the envelope is one curve
            lower_is_a = diff[0] < 0
            pick = a if (pd.kind == "min") == lower_is_a else b
            return (1.0,), (pick,)
    return None


@njit(cache=True, inline="always")
def _hermite2(h, t, r):
    """Both Hermite interpolants of a ``bayes_table`` at range r: (d, h(d))."""
    x = r / h
    i = int(x)
    if i >= t.shape[0] - 1:
        i = t.shape[0] - 2
        x = i + 1.0
    u = x - i
    u2 = u * u
    u3 = u2 * u
    b0 = 2.0 * u3 - 3.0 * u2 + 1.0
    b1 = u3 - 2.0 * u2 + u
    b2 = 3.0 * u2 - 2.0 * u3
    b3 = u3 - u2
    d = b0 * t[i, 0] + b1 * t[i, 1] + b2 * t[i + 1, 0] + b3 * t[i + 1, 1]
    e = b0 * t[i, 2] + b1 * t[i, 3] + b2 * t[i + 1, 2] + b3 * t[i + 1, 3]
    return d, e


@njit(cache=True)
def bayes_rewards_tab(ex, ey, admissible, nx, ny, s, radius, alt, state, h, t, fa, zeta, exact):
    """:func:`bayes_rewards` with ``d`` and ``h(d)`` from a :func:`bayes_table`."""
    n = ex.shape[0]
    out = np.zeros(n)
    hf = _h(fa)
    cells, ranges = _buffers(nx, ny, s, radius)
    for a in range(n):
        if not admissible[a]:
            continue
        m = _gather(ex[a], ey[a], nx, ny, s, radius, alt, cells, ranges)
        total = 0.0
        for j in range(m):
            r = ranges[j]
            c = cells[j]
            d, hd = _hermite2(h, t, r)
            p = state[0, c]
            if exact:
                q = d * p + fa * (1.0 - p)
                total += _h(q) - p * hd - (1.0 - p) * hf
            else:
                pnew, _ = _bayes_post(p, p > zeta, d, fa)
                total += _h(p) - _h(pnew)
        out[a] = total
    return out


@njit(cache=True)
def scan_reports(
    x, y, targets, tab, h, t, max_range, alt, sig_r, sig_b, u, noise, fa_u, fa, fov_cells, nx, ny, s
):
    """The compiled twin of :func:`possearch.sensor.scan_in_area`, given its random draws.

    Returns the sorted distinct reporting cells and the per-target detection flags.
    """
    n_t = targets.shape[0]
    detected = np.zeros(n_t, dtype=np.bool_)
    cells = np.empty(n_t + fov_cells.shape[0], dtype=np.int64)
    k = 0
    width = nx * s
    height = ny * s
    for i in range(n_t):
        dx = targets[i, 0] - x
        dy = targets[i, 1] - y
        horiz = math.hypot(dx, dy)
        slant = math.sqrt(horiz * horiz + alt * alt)
        p = _curve(tab, h, t, slant) if slant <= max_range else 0.0
        if u[i] < p:
            detected[i] = True
            rr = horiz + sig_r * noise[0, i]
            bb = math.atan2(dy, dx) + sig_b * noise[1, i]
            xr = x + rr * math.cos(bb)
            yr = y + rr * math.sin(bb)
            if 0.0 <= xr <= width and 0.0 <= yr <= height:
                ix = min(math.floor(xr / s), nx - 1)
                iy = min(math.floor(yr / s), ny - 1)
                cells[k] = int(iy) * nx + int(ix)
                k += 1
    for j in range(fov_cells.shape[0]):
        if fa_u[j] < fa:
            cells[k] = fov_cells[j]
            k += 1
    return np.unique(cells[:k]), detected


@lru_cache(maxsize=64)
def pair_table(a: Curve, b: Curve, max_range_m: float) -> tuple[float, np.ndarray] | None:
    """Both spanning curves of a band on one Hermite node grid: rows ``(a, h a', b, h b')``.

    Sharing the grid lets a kernel compute the interpolation basis once for both curves.
    None unless both are eq. 18 curves.
    """
    if not (isinstance(a, GaussianCurve) and isinstance(b, GaussianCurve)):
        return None
    h = min(a.sigma_m, b.sigma_m) / HERMITE_NODES_PER_SIGMA
    n = int(math.ceil(max_range_m / h)) + 2
    if n > MAX_TABLE:
        return None
    r = np.arange(n) * h
    table = np.empty((n, 4))
    for col, c in ((0, a), (2, b)):
        z = (c.mu_m - r) / c.sigma_m
        table[:, col] = ndtr_(z)
        table[:, col + 1] = -_normal_pdf(z) / c.sigma_m * h
    return h, table


@njit(cache=True)
def poss_rewards_tab(
    ex, ey, admissible, nx, ny, s, radius, alt, state, h, t, fa_lo, fa_hi, f1, f0, combined, zeta
):
    """:func:`poss_rewards` with the band's two curves from one :func:`pair_table`."""
    n = ex.shape[0]
    out = np.zeros(n)
    cells, ranges = _buffers(nx, ny, s, radius)
    for a in range(n):
        if not admissible[a]:
            continue
        m = _gather(ex[a], ey[a], nx, ny, s, radius, alt, cells, ranges)
        total = 0.0
        for j in range(m):
            r = ranges[j]
            c = cells[j]
            va, vb = _hermite2(h, t, r)
            lo = min(va, vb)
            hi = max(va, vb)
            if combined:
                lo = lo + fa_lo * (1.0 - lo)
                hi = hi + fa_hi * (1.0 - hi)
            total += _poss_gain(state[0, c], state[1, c], lo, hi, f1, f0, zeta)
        out[a] = total
    return out


@njit(cache=True)
def inside(ex, ey, width, height):
    """``Grid.contains`` for the end poses: the closed rectangle S."""
    out = np.empty(ex.shape[0], dtype=np.bool_)
    for i in range(ex.shape[0]):
        out[i] = (ex[i] >= 0.0) and (ex[i] <= width) and (ey[i] >= 0.0) and (ey[i] <= height)
    return out


@njit(cache=True)
def choose(rewards, admissible, ex, ey, cx, cy, tie_tolerance):
    """:func:`possearch.planner.choose_action` compiled (same rule, same result)."""
    n = rewards.shape[0]
    best = -np.inf
    any_ok = False
    for i in range(n):
        if admissible[i]:
            any_ok = True
            if rewards[i] > best:
                best = rewards[i]
    if not any_ok:
        k = 0
        dmin = np.inf
        for i in range(n):
            d = np.hypot(ex[i] - cx, ey[i] - cy)
            if d < dmin:
                dmin = d
                k = i
        return k
    tol = tie_tolerance * max(1.0, abs(best))
    for i in range(n):
        if admissible[i] and rewards[i] >= best - tol:
            return i
    return 0


@njit(cache=True)
def apply_report_cells(
    cells,
    ranges,
    report_cells,
    state,
    est,
    kind,
    ka,
    ha,
    ta,
    kb,
    hb,
    tb,
    mode,
    fa,
    fa_lo,
    fa_hi,
    f1,
    f0,
    combined,
    tau,
):
    """:func:`apply_scan` with the measurement set as sorted reporting cells (one call)."""
    reported = mark_reports(cells, report_cells)
    return apply_scan(
        cells,
        ranges,
        reported,
        state,
        est,
        kind,
        ka,
        ha,
        ta,
        kb,
        hb,
        tb,
        mode,
        fa,
        fa_lo,
        fa_hi,
        f1,
        f0,
        combined,
        tau,
    )
