"""Possibilistic presence/absence maps (SPEC §4; paper eqs. 8-17).

Plain functions on arrays, and :class:`PossibilisticMap` which holds the two maps.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from possearch.belief._forms import PossForm
from possearch.belief._poss_kernels import band_detection  # noqa: F401 - PossForm's overloads
from possearch.belief.base import GridBelief, Params
from possearch.world._tables import (
    HERMITE_NODES_PER_SIGMA,
    NO_ARRAY,
    CurveTable,
    Hermite,
    Mix,
    hermite_table,
)
from possearch.world.grid import Grid
from possearch.world.sensor import (
    Band,
    EnvelopeCurve,
    GaussianCurve,
    SensorKnowledge,
    cell_detection,
    gaussian_nodes,
    tabulate,
)


def interval_possibilities(
    lo: NDArray[np.float64] | float, hi: NDArray[np.float64] | float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Possibilities of a report (``X1``) and of no report (``X0``) from ``[lo, hi]``.

    Paper eqs. 8-9: ``X1 = hi / max(1 - lo, hi)``, ``X0 = (1 - lo) / max(1 - lo, hi)``.
    Used with the detection band (``D1, D0``) and the false-alarm interval (``F1, F0``).
    For ``0 <= lo <= hi <= 1`` the denominator is at least 1/2, so no division by 0.
    """
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    m = np.maximum(1.0 - lo, hi)
    return hi / m, (1.0 - lo) / m


def possibilistic_posterior(
    pi1: NDArray[np.float64],
    pi0: NDArray[np.float64],
    report: NDArray[np.bool_],
    d1: NDArray[np.float64],
    d0: NDArray[np.float64],
    f1: NDArray[np.float64] | float,
    f0: NDArray[np.float64] | float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Possibilistic Bayes-like update of one scan (paper eqs. 10-13).

    no report: ``Pi1' = D0 Pi1 / m``, ``Pi0' = F0 Pi0 / m``, ``m = max(D0 Pi1, F0 Pi0)``;
    report:    ``Pi1' = D1 Pi1 / m``, ``Pi0' = F1 Pi0 / m``, ``m = max(D1 Pi1, F1 Pi0)``.

    Where ``m = 0`` (an impossible observation) the prior is kept and flagged.
    """
    a1 = np.where(report, d1, d0) * pi1
    a0 = np.where(report, f1, f0) * pi0
    m = np.maximum(a1, a0)
    impossible = m <= 0.0
    safe = np.where(impossible, 1.0, m)
    return (
        np.where(impossible, pi1, a1 / safe),
        np.where(impossible, pi0, a0 / safe),
        impossible,
    )


def possibilistic_uncertainty(
    pi1: NDArray[np.float64], pi0: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Per-cell term of the possibilistic entropy ``1 - |Pi1 - Pi0|`` (paper eq. 16)."""
    return 1.0 - np.abs(pi1 - pi0)


def band_form(band: Band, max_range_m: float) -> CurveTable:
    """The band as the kernels take it: ``min`` and ``max`` of two curve tables."""
    lo, hi = band.lo, band.hi
    if isinstance(lo, EnvelopeCurve) and isinstance(hi, EnvelopeCurve):
        if lo.a is hi.a and lo.b is hi.b:
            return tabulate(lo, max_range_m)  # Mix(a, b, 0): min and max of a, b
    # any other band: lo <= hi, so min/max of the pair are (lo, hi)
    a, b = tabulate(lo, max_range_m), tabulate(hi, max_range_m)
    if isinstance(a.form, Mix) or isinstance(b.form, Mix):
        raise ValueError("a band of band envelopes is not supported; give two curves")
    return CurveTable(Mix(a.form, b.form, 0.0), a.ta, b.ta)


@lru_cache(maxsize=64)
def pair_table(band: Band, max_range_m: float) -> tuple[Hermite, NDArray[np.float64]] | None:
    """Both spanning eq. 18 curves of a band on one Hermite node grid: columns (a, b).

    Sharing the grid lets the reward compute the interpolation basis once for both curves.
    None unless the band is the envelope of two eq. 18 curves.
    """
    lo = band.lo
    if not isinstance(lo, EnvelopeCurve):
        return None
    a, b = lo.a, lo.b
    if not (isinstance(a, GaussianCurve) and isinstance(b, GaussianCurve)):
        return None
    h = min(a.sigma_m, b.sigma_m) / HERMITE_NODES_PER_SIGMA
    try:
        return hermite_table([gaussian_nodes(a), gaussian_nodes(b)], h, max_range_m)
    except OverflowError:
        return None


def prior_state(
    n_cells: int, prior: tuple[NDArray[np.float64], NDArray[np.float64]] | None
) -> NDArray[np.float64]:
    """Initial ``(Pi1, Pi0)`` from a prior interval, as eqs. 8-9 (SPEC §10.3); 1 for ignorance."""
    if prior is None:
        return np.ones((2, n_cells))
    pi1, pi0 = interval_possibilities(*prior)
    return np.stack([pi1, pi0]).astype(np.float64)


class PossibilisticMap(GridBelief):
    """Possibility of presence ``Pi1`` and of absence ``Pi0`` (SPEC §4).

    Parameters
    ----------
    grid : the area (or a number of cells, for small tests)
    sensor : what the searcher knows: the band of detection curves ``[lo(d), hi(d)]``, the
        false-alarm interval (equal bounds for a precise F), the detection model
        (``"combined"``: cell-level ``1-(1-D)(1-F)`` on both bounds, or ``"paper"``, SPEC
        §2.4), the sensing geometry
    tau : estimate threshold on the necessity of presence ``Pi1 - Pi0`` (SPEC §6)
    zeta : threshold of the hypothesised report (paper eq. 17; paper 0.8)
    prior : ``(p_lo, p_hi)`` per cell, or None for ignorance (``Pi1 = Pi0 = 1``)
    """

    variables = ("Pi1", "Pi0")

    def __init__(
        self,
        grid: Grid | int,
        sensor: SensorKnowledge,
        tau: float = 0.8,
        zeta: float = 0.8,
        prior: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
        reward: str = "hypothesis",
    ) -> None:
        self.sensor = sensor
        self.band = sensor.require_band()
        self.reward = reward
        self.fa_lo = float(sensor.fa_lo)
        self.fa_hi = float(sensor.fa_hi)  # type: ignore[arg-type]
        self.detection_model = sensor.detection_model
        f1, f0 = interval_possibilities(self.fa_lo, self.fa_hi)
        self.f1, self.f0 = float(f1), float(f0)
        n = grid.n_cells if isinstance(grid, Grid) else int(grid)
        super().__init__(
            grid, prior_state(n, prior), tau, zeta, sensor.max_range_m, sensor.altitude_m
        )

    @property
    def reward_kind(self) -> str:
        return self.reward

    def kernel_form(self) -> tuple[PossForm, NDArray, NDArray, NDArray]:
        band = band_form(self.band, self.max_range_m)
        pair = pair_table(self.band, self.max_range_m)
        form = PossForm(
            band.form,  # type: ignore[arg-type]  # a Mix, by construction
            self.fa_lo,
            self.fa_hi,
            self.f1,
            self.f0,
            self.detection_model == "combined",
            self.zeta,
            None if pair is None else pair[0],
            self.reward == "checking",
        )
        return form, band.ta, band.tb, NO_ARRAY if pair is None else pair[1]

    def params(self, ranges: NDArray[np.float64]) -> Params:
        pd_lo, pd_hi = self.band.bounds(ranges)
        lo = cell_detection(pd_lo, self.fa_lo, self.detection_model)
        hi = cell_detection(pd_hi, self.fa_hi, self.detection_model)
        return interval_possibilities(lo, hi)

    def posterior(
        self, state: NDArray[np.float64], report: NDArray[np.bool_], params: Params
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        pi1, pi0, imp = possibilistic_posterior(
            state[0], state[1], report, params[0], params[1], self.f1, self.f0
        )
        return np.stack([pi1, pi0]), imp

    def uncertainty(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return possibilistic_uncertainty(state[0], state[1])

    def presence(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return state[0] - state[1]

    def expected_uncertainty(
        self, state: NDArray[np.float64], params: Params
    ) -> NDArray[np.float64]:
        new, _ = self.posterior(state, self.hypothesis(state), params)
        return self.uncertainty(new)

    def cell_gains(self, state: NDArray[np.float64], params: Params) -> NDArray[np.float64]:
        """Eq. 17, or the checking reward: ``sum_z m_z |N_z - N| / sum_z m_z`` with ``m_z``
        the normaliser of eqs. 10-13 under outcome z (docs/robust.md)."""
        if self.reward != "checking":
            return super().cell_gains(state, params)
        d1, d0 = params
        pi1, pi0 = state[0], state[1]
        n = pi1 - pi0
        parts = []
        for d, f in ((d1, self.f1), (d0, self.f0)):
            a1, a0 = d * pi1, f * pi0
            m = np.maximum(a1, a0)
            with np.errstate(invalid="ignore", divide="ignore"):
                parts.append((m, np.where(m > 0, (a1 - a0) / m, 0.0)))
        (m1, n1), (m0, n0) = parts
        total = m1 + m0
        with np.errstate(invalid="ignore", divide="ignore"):
            g = (m1 * np.abs(n1 - n) + m0 * np.abs(n0 - n)) / total
        return np.where(total > 0, g, 0.0)

    def maps(self) -> dict[str, NDArray[np.float64]]:
        return {
            "Pi1": self.state[0],
            "Pi0": self.state[1],
            "necessity": 1.0 - self.state[1],
        }
