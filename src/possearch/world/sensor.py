"""Sensor model (SPEC §2): detection curves, interval bands, false alarms, simulated scans.

The curves are NumPy callables (the reference); :func:`tabulate` gives each its compiled
form (:mod:`possearch.world._tables`). :class:`Simulator` is the truth's own compiled
scan; :func:`possearch.reference.sensor.scan_in_area` is its NumPy reference.

A *detection curve* is any callable that maps an array of ranges (metres) to an array of
probabilities of detection. Every curve used by possearch is cut to 0 beyond the
instrumented range ``max_range`` (SPEC §2.2); that cut is applied where curves are
evaluated (the sensing area never reaches past ``max_range``), not inside the curves.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr

from possearch._jit import c_vector, compiled_for
from possearch.world._geometry import disk as compiled_disk
from possearch.world._scan import TruthForm, scan_reports
from possearch.world._tables import (
    HERMITE_NODES_PER_SIGMA,
    NO_ARRAY,
    CurveTable,
    Linear,
    Mix,
    hermite_table,
)
from possearch.world.grid import Grid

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
class MixtureCurve:
    """``(1 - w) lo(d) + w hi(d)`` point-wise (SPEC §2.1, §10.4).

    ``w = 1/2`` is the mid-point model of the mismatched Bayesian baseline (not the curve
    of averaged parameters); ``w = t`` is member t of the mixture band family.
    """

    lo: Curve
    hi: Curve
    w: float = 0.5

    def __call__(self, d: NDArray[np.float64]) -> NDArray[np.float64]:
        return (1.0 - self.w) * self.lo(d) + self.w * self.hi(d)


def MidpointCurve(lo: Curve, hi: Curve) -> MixtureCurve:  # noqa: N802 - the 0.1 name
    """The point-wise mid-point ``(lo + hi) / 2`` of a band."""
    return MixtureCurve(lo, hi, 0.5)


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
    def mid(self) -> MixtureCurve:
        return MixtureCurve(self.lo, self.hi, 0.5)

    def member(self, w: float) -> MixtureCurve:
        """The mixture-family curve ``(1 - w) lo + w hi`` (SPEC §10.4)."""
        return MixtureCurve(self.lo, self.hi, float(w))


def range_grid(max_range_m: float, n: int = 4001) -> NDArray[np.float64]:
    """The fine grid of ranges on which curves are checked (0 .. max_range, n points)."""
    return np.linspace(0.0, max_range_m, n)


#: the families of curves that span a band (SPEC §10.4)
BAND_FAMILIES = ("mixture", "parameters")


def band_member(a: Curve, b: Curve, t: float, family: str, max_range_m: float) -> Curve:
    """Member ``t`` (0..1) of the family of curves spanning the band of ``a`` and ``b``.

    ``"mixture"``: ``(1 - t) lo + t hi`` point-wise (t = 0 the lower curve, 1/2 the
    mid-point of ``bayes-mid``, 1 the upper curve). ``"parameters"`` (two eq. 18 curves):
    eq. 18 with ``(mu, sigma) = (1 - t)(mu_a, sigma_a) + t (mu_b, sigma_b)``, ``a`` the
    curve lower at short range (the first range of :func:`range_grid` where they differ).
    """
    if family == "mixture":
        return Band.from_pair(a, b).member(t)
    if not (isinstance(a, GaussianCurve) and isinstance(b, GaussianCurve)):
        raise ValueError("the parameters family needs two eq. 18 curves")
    d = range_grid(max_range_m)
    differ = np.nonzero(np.abs(a(d) - b(d)) > 1e-12)[0]
    if differ.size and a(d[differ[:1]])[0] > b(d[differ[:1]])[0]:
        a, b = b, a
    t = float(t)
    return GaussianCurve(
        (1.0 - t) * a.mu_m + t * b.mu_m,
        (1.0 - t) * a.sigma_m + t * b.sigma_m,
    )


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


def cell_detection(
    pd: NDArray[np.float64], fa: float | NDArray[np.float64], model: str
) -> NDArray[np.float64]:
    """Cell-level probability of a report from a cell that holds a target (SPEC §2.4).

    ``model="combined"``: ``1 - (1 - D)(1 - F)`` (the target is detected or a false alarm
    occurs), computed as ``D + F (1 - D)`` so that a tiny D is not lost to rounding;
    ``model="paper"``: ``D`` as written in the paper.
    """
    if model == "combined":
        return pd + fa * (1.0 - pd)
    return pd


def _normal_pdf(z: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi)


def gaussian_nodes(curve: GaussianCurve) -> Callable:
    """Exact values and slopes of eq. 18 at ranges ``r``, for :func:`hermite_table`."""

    def fn(r: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        z = (curve.mu_m - r) / curve.sigma_m
        return ndtr(z), -_normal_pdf(z) / curve.sigma_m

    return fn


def gaussian_table_nodes(sigma_m: float, max_range_m: float) -> int:
    """Nodes of the eq. 18 table of a curve of spread ``sigma_m`` (bounded by MAX_TABLE)."""
    return int(math.ceil(max_range_m * HERMITE_NODES_PER_SIGMA / sigma_m)) + 2


#: a curve the kernels know nothing about is sampled at this many ranges, linearly
SAMPLED_POINTS = 100_001


def tabulate(curve: Curve, max_range_m: float) -> CurveTable:
    """The compiled form of a curve on ``[0, max_range_m]``.

    eq. 18 exactly (Hermite to rounding level), user tables exactly (linear), envelopes and
    mixtures of those exactly; any other callable sampled at :data:`SAMPLED_POINTS`
    evenly spaced ranges and interpolated linearly (documented approximation). Cached per
    (curve, range): missions of one experiment share their tables.
    """
    try:
        return _tabulate_cached(curve, float(max_range_m))
    except TypeError:  # an unhashable user callable
        return _tabulate(curve, float(max_range_m))


@lru_cache(maxsize=128)
def _tabulate_cached(curve: Curve, max_range_m: float) -> CurveTable:
    return _tabulate(curve, max_range_m)


def _tabulate(curve: Curve, max_range_m: float) -> CurveTable:
    pair = spanning_pair(curve)
    if pair is not None:
        a, b, w = pair
        sa, sb = _single(a, max_range_m), _single(b, max_range_m)
        return CurveTable(Mix(sa.form, sb.form, w), sa.ta, sb.ta)  # type: ignore[arg-type]
    return _single(curve, max_range_m)


def _single(curve: Curve, max_range_m: float) -> CurveTable:
    """One curve's table: eq. 18 and user tables exactly, anything else sampled."""
    if isinstance(curve, GaussianCurve):
        h = curve.sigma_m / HERMITE_NODES_PER_SIGMA
        form, table = hermite_table([gaussian_nodes(curve)], h, max_range_m)
        return CurveTable(form, table, NO_ARRAY)
    if isinstance(curve, TableCurve):
        t = np.column_stack([np.asarray(curve.range_m, float), np.asarray(curve.pd, float)])
        return CurveTable(Linear(t.shape[0]), t, NO_ARRAY)
    r = np.linspace(0.0, max_range_m, SAMPLED_POINTS)
    t = np.column_stack([r, np.asarray(curve(r), dtype=np.float64)])
    return CurveTable(Linear(SAMPLED_POINTS), t, NO_ARRAY)


def spanning_pair(curve: Curve) -> tuple[Curve, Curve, float] | None:
    """``(a, b, w)`` when ``curve`` is ``(1 - w) min(a, b) + w max(a, b)``, else None."""
    if isinstance(curve, EnvelopeCurve):
        return curve.a, curve.b, 0.0 if curve.kind == "min" else 1.0
    if (
        isinstance(curve, MixtureCurve)
        and isinstance(curve.lo, EnvelopeCurve)
        and isinstance(curve.hi, EnvelopeCurve)
        and curve.lo.a is curve.hi.a
        and curve.lo.b is curve.hi.b
        and curve.lo.kind == "min"
        and curve.hi.kind == "max"
    ):
        return curve.lo.a, curve.lo.b, curve.w
    return None


@dataclass(frozen=True)
class SensorKnowledge:
    """What the searcher knows about its sensor, as one record (SPEC §2): the Pd band, the
    false-alarm interval ``[fa_lo, fa_hi]`` (``fa_hi`` defaults to ``fa_lo``: a precise F),
    the cell-level detection model (SPEC §2.4) and the sensing geometry (instrumented range,
    default: the grid's diagonal; altitude). Every belief takes one; a Bayes belief takes
    its curve beside it (which curve it trusts is the method's choice, SPEC §3)."""

    band: Band | None = None
    fa_lo: float = 0.0
    fa_hi: float | None = None
    detection_model: str = "combined"
    max_range_m: float | None = None
    altitude_m: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "fa_lo", float(self.fa_lo))
        hi = self.fa_lo if self.fa_hi is None else float(self.fa_hi)
        object.__setattr__(self, "fa_hi", hi)

    @property
    def false_alarm(self) -> float:
        """The precise F a Bayes belief uses: the interval's mid-point (F itself if precise)."""
        return 0.5 * (self.fa_lo + float(self.fa_hi))  # type: ignore[arg-type]

    @property
    def combined(self) -> bool:
        return self.detection_model == "combined"

    def require_band(self) -> Band:
        if self.band is None:
            raise ValueError("this belief needs the sensor's Pd band (SensorKnowledge.band)")
        return self.band


@dataclass(frozen=True)
class SensorTruth:
    """What the simulator knows: the true curve and false-alarm rate, and the noise."""

    pd: Curve
    false_alarm: float
    max_range_m: float
    sigma_range_m: float
    sigma_bearing_rad: float
    altitude_m: float = 0.0


def _plain(x: Any, y: Any, targets: Any, u: Any, noise: Any, fa_u: Any, cells: Any) -> bool:
    """A scan's position, targets, draws and sensing area as the bound kernel takes them."""
    return (type(x) is float and type(y) is float and c_vector(targets, np.float64, 2)
            and c_vector(u, np.float64) and c_vector(noise, np.float64, 2)
            and c_vector(fa_u, np.float64) and c_vector(cells, np.int64))  # fmt: skip


class Simulator:
    """The truth's compiled scan: sensing area, detections, noise, false alarms.

    Independent of any searcher: it evaluates the true curve from its own table.
    """

    def __init__(self, grid: Grid, truth: SensorTruth) -> None:
        self.grid = grid
        self.truth = truth
        table = tabulate(truth.pd, truth.max_range_m)
        self.ta, self.tb = table.ta, table.tb
        self.form = TruthForm(
            table.form,
            float(truth.false_alarm),
            float(truth.max_range_m),
            float(truth.altitude_m),
            float(truth.sigma_range_m),
            float(truth.sigma_bearing_rad),
        )
        self._bound: tuple | None = None  # scan_reports for this simulator's records (scan)

    def sensing_area(self, x: float, y: float) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """L_k: the sorted active cells within ``max_range`` and their slant ranges."""
        return compiled_disk(x, y, self.grid.form, self.truth.max_range_m, self.truth.altitude_m)

    def scan(
        self, rng: np.random.Generator, x: float, y: float, targets: NDArray[np.float64]
    ) -> Scan:
        """One 360-degree scan from ``(x, y)``; the same draws as the NumPy reference
        :func:`possearch.reference.sensor.scan_in_area`."""
        fov_cells, fov_ranges = self.sensing_area(x, y)
        n_t = targets.shape[0]
        u = rng.random(n_t)
        noise = rng.standard_normal((2, n_t))
        fa_u = rng.random(fov_cells.shape[0])
        g = self.grid.form
        args = (x, y, targets, self.form, self.ta, self.tb, u, noise, fa_u, fov_cells, g)
        # the kernel's entry point bound to this simulator's own records (the truth's and the
        # grid's: half of the call's typing, possearch._jit.compiled_for); what comes from
        # outside (the position, the targets, the draws, the sensing area) is checked
        b = self._bound
        plain = _plain(x, y, targets, u, noise, fa_u, fov_cells)
        if (b is not None and b[0] is self.form and b[1] is self.ta and b[2] is self.tb
                and b[3] is g and plain):  # fmt: skip
            reports, detected = b[4](*args)
        else:
            reports, detected = scan_reports(*args)
            if plain:
                entry = compiled_for(scan_reports, args) or scan_reports
                self._bound = (self.form, self.ta, self.tb, g, entry)
        return Scan(fov_cells, fov_ranges, reports, detected)


class Scan(NamedTuple):
    """One simulated scan: the measurement set and what the simulator knows about it.

    Attributes
    ----------
    fov_cells, fov_ranges : the sensing area L_k (sorted active cells and slant ranges)
    report_cells : sorted active cells that hold at least one report (targets and false
        alarms merged; SPEC §2.3), possibly outside L_k
    detected : bool per true target, detected in this scan
    """

    fov_cells: NDArray[np.int64]
    fov_ranges: NDArray[np.float64]
    report_cells: NDArray[np.int64]
    detected: NDArray[np.bool_]
