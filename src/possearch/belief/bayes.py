"""Bayesian threat map (SPEC §3; paper eqs. 1-4).

Plain functions on arrays (the reference), the reward table of the compiled path, and
:class:`BayesMap`, which holds the map.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from possearch._jit import compiled_for
from possearch.belief._bayes_kernels import (  # noqa: F401 - bayes_gain: BayesForm's overloads
    TANGENT_BINS,
    bayes_gain,
    contending_sums,
)
from possearch.belief._forms import BayesForm
from possearch.belief.base import Capabilities, GridBelief, Params, plain_poses
from possearch.world._tables import (
    NO_ARRAY,
    CurveTable,
    Hermite,
    Mix,
    hermite_at_midnodes,
    hermite_table,
)
from possearch.world.grid import Grid
from possearch.world.sensor import (
    HERMITE_NODES_PER_SIGMA,
    Curve,
    GaussianCurve,
    SensorKnowledge,
    cell_detection,
    gaussian_nodes,
    spanning_pair,
    tabulate,
)


def binary_entropy(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """``-p log2 p - (1-p) log2(1-p)`` in bits, with ``0 log 0 = 0`` (paper eq. 1 summand)."""
    p = np.asarray(p, dtype=np.float64)
    q = 1.0 - p
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -(
            np.where(p > 0.0, p * np.log2(np.where(p > 0.0, p, 1.0)), 0.0)
            + np.where(q > 0.0, q * np.log2(np.where(q > 0.0, q, 1.0)), 0.0)
        )
    return h


def bayes_posterior(
    p: NDArray[np.float64],
    report: NDArray[np.bool_],
    d: NDArray[np.float64],
    f: NDArray[np.float64] | float,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Bayes update of the probability of presence (paper eqs. 2 and 3).

    no report: ``P' = (1-D) P / [(1-D) P + (1-F)(1-P)]``;
    report:    ``P' = D P / [D P + F (1-P)]``.

    Where the denominator is 0 (an impossible observation) the prior is kept and the
    cell is flagged in the second output.
    """
    f = np.broadcast_to(np.asarray(f, dtype=np.float64), np.shape(p))
    num = np.where(report, d * p, (1.0 - d) * p)
    other = np.where(report, f * (1.0 - p), (1.0 - f) * (1.0 - p))
    den = num + other
    impossible = den <= 0.0
    safe = np.where(impossible, 1.0, den)
    return np.where(impossible, p, num / safe), impossible


def report_probability(
    p: NDArray[np.float64], d: NDArray[np.float64], f: NDArray[np.float64] | float
) -> NDArray[np.float64]:
    """Predictive probability of a report, ``q = D P + F (1 - P)`` (SPEC §3)."""
    return d * p + f * (1.0 - p)


def expected_entropy(
    p: NDArray[np.float64], d: NDArray[np.float64], f: NDArray[np.float64] | float
) -> NDArray[np.float64]:
    """Exact expected entropy of each cell after one scan (SPEC §3, eq. 4 expectation).

    ``E[h(P')] = q h(P'_report) + (1 - q) h(P'_no report)``. An outcome of probability 0
    contributes 0 whatever its (undefined) posterior.
    """
    q = report_probability(p, d, f)
    p_rep, _ = bayes_posterior(p, np.ones(np.shape(p), dtype=bool), d, f)
    p_no, _ = bayes_posterior(p, np.zeros(np.shape(p), dtype=bool), d, f)
    return q * binary_entropy(p_rep) + (1.0 - q) * binary_entropy(p_no)


def _entropy_slope(d: NDArray[np.float64]) -> NDArray[np.float64]:
    """``dh/dd = log2((1 - d) / d)``, 0 at the ends (where h is not differentiable)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inside = (d > 0) & (d < 1)
        return np.where(inside, np.log2(np.where(d < 1, 1 - d, 1.0) / np.where(d > 0, d, 1.0)), 0.0)


def _smooth_parts(pd: Curve, max_range_m: float):
    """``pd`` as a weighted sum of eq. 18 curves, when it is smooth; else None."""
    if isinstance(pd, GaussianCurve):
        return (1.0,), (pd,)
    pair = spanning_pair(pd)
    if pair is None:
        return None
    a, b, w = pair
    if not (isinstance(a, GaussianCurve) and isinstance(b, GaussianCurve)):
        return None
    if w == 0.5:
        return (0.5, 0.5), (a, b)  # (min + max)/2 = (a + b)/2: smooth
    r = np.linspace(0.0, max_range_m, 20001)
    diff = a(r) - b(r)
    if not (np.all(diff < 0) or np.all(diff > 0)):
        return None  # the curves cross: min and max have kinks
    lower, upper = (a, b) if diff[0] < 0 else (b, a)
    parts = [(wt, c) for wt, c in ((1.0 - w, lower), (w, upper)) if wt != 0.0]
    return tuple(p[0] for p in parts), tuple(p[1] for p in parts)


@lru_cache(maxsize=64)
def reward_table(
    pd: Curve, fa: float, combined: bool, max_range_m: float
) -> tuple[Hermite, NDArray[np.float64]] | None:
    """Hermite nodes of the cell-level Pd ``d(r)`` and of its entropy ``h(d(r))``, or None.

    For Bayes the reward needs, per cell, ``d`` and ``h(d)`` at the cell's range; both are
    smooth functions of range when the curve is eq. 18, the mid-point of two eq. 18
    curves, or a mixture of two that do not cross. Nodes carry exact values and slopes;
    the table is accepted only if the interpolant matches the exact functions at every
    mid-node (where cubic Hermite errs most) within 1e-13, else a finer step is tried,
    else None (the kernels then evaluate the curve and the entropy directly).
    """
    parts = _smooth_parts(pd, max_range_m)
    if parts is None:
        return None
    weights, curves = parts
    f = fa if combined else 0.0
    nodes = [gaussian_nodes(c) for c in curves]

    def detection(r):
        dd = sum(w * n(r)[0] for w, n in zip(weights, nodes, strict=True))
        ds = sum(w * n(r)[1] for w, n in zip(weights, nodes, strict=True))
        return cell_detection(dd, f, "combined"), (1.0 - f) * ds

    def entropy(r):
        d, slope = detection(r)
        return binary_entropy(d), _entropy_slope(d) * slope

    sigma = min(c.sigma_m for c in curves)
    for per_sigma in (HERMITE_NODES_PER_SIGMA, 2 * HERMITE_NODES_PER_SIGMA):
        h = sigma / per_sigma
        try:
            form, table = hermite_table([detection, entropy], h, max_range_m)
        except OverflowError:
            return None
        mid = np.arange(table.shape[0] - 1) * h + 0.5 * h
        d_mid = detection(mid)[0]
        e_mid = entropy(mid)[0]
        if (
            np.max(np.abs(hermite_at_midnodes(table, 0) - d_mid)) < 1e-13
            and np.max(np.abs(hermite_at_midnodes(table, 2) - e_mid)) < 1e-13
        ):
            return form, table
    return None


@lru_cache(maxsize=1)
def entropy_tangents(bins: int = TANGENT_BINS) -> NDArray[np.float64]:
    """Row ``k``: intercept and slope of the tangent of ``h`` at ``(k + 1/2) / bins``, the
    middle of bin ``k`` of ``[0, 1]`` (``bins + 1`` rows; the last one's point is clipped
    inside); ``[0, 2]`` holds the most any line is in absolute value on ``[0, 1]``. ``h`` is
    concave, so each line lies above it on all of ``[0, 1]``; the bound of
    :func:`~possearch.belief._bayes_kernels.contending_sums` reads the line of ``q``'s bin."""
    c = np.minimum((np.arange(bins + 1) + 0.5) / bins, 1.0 - 0.5 / bins)
    slope = np.log2((1.0 - c) / c)
    out = np.zeros((bins + 1, 3))
    out[:, 0] = binary_entropy(c) - slope * c
    out[:, 1] = slope
    out[0, 2] = np.max(np.abs(out[:, 0]) + np.abs(out[:, 1]))  # the most a line is on [0, 1]
    out.setflags(write=False)
    return out


def prior_state(
    n_cells: int, prior: tuple[NDArray[np.float64], NDArray[np.float64]] | None
) -> NDArray[np.float64]:
    """Initial ``P``: the mid-point of the prior interval (SPEC §10.3); 0.5 for ignorance."""
    if prior is None:
        return np.full((1, n_cells), 0.5)
    lo, hi = prior
    return (0.5 * (np.asarray(lo, dtype=np.float64) + np.asarray(hi, dtype=np.float64)))[None, :]


class BayesMap(GridBelief):
    """The threat map ``P[n] = Pr{target in n | Z_1..k}`` (SPEC §3).

    Parameters
    ----------
    grid : the area (or a number of cells, for small tests)
    sensor : what the searcher knows of its sensor (F: the interval's mid-point, the
        detection model of SPEC §2.4, range, altitude)
    pd : the detection curve this searcher believes (true, mid-point, lo, hi or any)
    tau : estimate threshold, ``P > tau`` (SPEC §6)
    zeta : threshold of the single-hypothesis reward
    reward : ``"exact"`` expectation (default) or ``"single"`` hypothesised realisation
    prior : ``(p_lo, p_hi)`` per cell, or None for ignorance (P = 0.5)
    """

    variables = ("P",)

    def __init__(
        self,
        grid: Grid | int,
        sensor: SensorKnowledge,
        pd: Curve,
        tau: float = 0.8,
        zeta: float = 0.8,
        reward: str = "exact",
        prior: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    ) -> None:
        self.sensor = sensor
        self.pd = pd
        self.false_alarm = sensor.false_alarm
        self.detection_model = sensor.detection_model
        self.reward_mode = reward
        self.reward_exact = reward == "exact"
        n = grid.n_cells if isinstance(grid, Grid) else int(grid)
        super().__init__(
            grid, prior_state(n, prior), tau, zeta, sensor.max_range_m, sensor.altitude_m
        )
        self._bound_contending: tuple | None = None  # see contending_rewards

    @property
    def reward_kind(self) -> str:
        return "exact" if self.reward_exact else "hypothesis"

    @property
    def assumed_curve(self) -> Curve:
        return self.pd

    def declare(self) -> Capabilities:
        """Exact reward: submodular; the range bound holds when the cell-level detection
        probability does not rise on [altitude, range] (checked on 2 001 ranges)."""
        exact = self.reward_exact
        falls = False
        if exact:
            r = np.linspace(self.altitude_m, self.max_range_m, 2001)
            d = np.asarray(self.params(r)[0], dtype=np.float64)
            falls = bool(np.all(np.diff(d) <= 1e-12))
        contending = exact and self.form is not None and self.form[0].table is not None
        return Capabilities(self.form is not None, self.reward_kind, exact, falls,
                            contending=contending)  # fmt: skip

    def kernel_form(self) -> tuple[BayesForm, NDArray, NDArray, NDArray]:
        combined = self.detection_model == "combined"
        f = self.false_alarm
        curve = tabulate(self.pd, self.max_range_m)
        if not isinstance(curve.form, Mix):
            # one record type for every Bayes belief, so the drivers compile once for all:
            # (1 - 0) min(a, a) + 0 max(a, a) is a, exactly
            curve = CurveTable(Mix(curve.form, curve.form, 0.0), curve.ta, curve.ta)
        reward = reward_table(self.pd, f, combined, self.max_range_m)
        form = BayesForm(
            curve.form,
            f,
            float(binary_entropy(np.array(f))),
            combined,
            self.zeta,
            self.reward_exact,
            None if reward is None else reward[0],
        )
        return form, curve.ta, curve.tb, NO_ARRAY if reward is None else reward[1]

    def contending_rewards(
        self,
        ex: NDArray[np.float64],
        ey: NDArray[np.float64],
        admissible: NDArray[np.bool_],
        tie_tolerance: float,
    ) -> NDArray[np.float64]:
        """:meth:`rewards_at` at every action SPEC §5's tie rule may choose, ``-inf`` at the
        others (each proved below the tie band by an upper bound of its reward). Exact
        reward with the reward table: :func:`~possearch.belief._bayes_kernels.contending_sums`
        (the logarithms of one or two poses instead of every pose's); otherwise every
        reward."""
        if not self.capabilities().contending:
            return self.rewards_at(ex, ey, admissible)
        whole, state, g, tangents = self.form, self.state, self.grid.form, entropy_tangents()
        form, ta, tb, tt = whole
        args = (form, ta, tb, tt, tangents, state, g, self.max_range_m, self.altitude_m, ex, ey,
                admissible, float(self.n_active), float(tie_tolerance))  # fmt: skip
        b = self._bound_contending  # bound as the rewards are (GridBelief.rewards_at)
        if (b is not None and b[0] is whole and b[1] is state and b[2] is g and b[3] is tangents
                and plain_poses(ex, ey, admissible)):  # fmt: skip
            sums = b[4](*args)
        else:
            sums = contending_sums(*args)
            if plain_poses(ex, ey, admissible):
                entry = compiled_for(contending_sums, args) or contending_sums
                self._bound_contending = (whole, state, g, tangents, entry)
        return sums / self.n_active

    def params(self, ranges: NDArray[np.float64]) -> Params:
        return (cell_detection(self.pd(ranges), self.false_alarm, self.detection_model),)

    def posterior(
        self, state: NDArray[np.float64], report: NDArray[np.bool_], params: Params
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        p, imp = bayes_posterior(state[0], report, params[0], self.false_alarm)
        return p[None, :], imp

    def uncertainty(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return binary_entropy(state[0])

    def presence(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return state[0]

    def expected_uncertainty(
        self, state: NDArray[np.float64], params: Params
    ) -> NDArray[np.float64]:
        if self.reward_mode == "single":
            new, _ = self.posterior(state, self.hypothesis(state), params)
            return self.uncertainty(new)
        return expected_entropy(state[0], params[0], self.false_alarm)

    def reward_of_scans(self, scans, times=None, poses=None) -> float:
        """Exact expected entropy decrease over several scans of one action (``times`` and
        ``poses`` are for beliefs of moving targets; a map ignores them).

        Every cell carries the tree of its possible outcomes (``2**len(scans)`` leaves,
        weighted by their predictive probabilities); a cell outside a scan's sensing area
        passes through that scan unchanged.
        """
        if self.reward_mode == "single":
            return super().reward_of_scans(scans)
        union = np.unique(np.concatenate([c for c, _ in scans]))
        p0 = self.state[0, union]
        prob = np.ones((union.size, 1))
        post = p0[:, None].copy()
        f = self.false_alarm
        for cells, ranges in scans:
            pos = np.searchsorted(union, cells)
            d = np.zeros(union.size)
            seen = np.zeros(union.size, dtype=bool)
            d[pos] = self.params(ranges)[0]
            seen[pos] = True
            dd = d[:, None]
            q = np.where(seen[:, None], report_probability(post, dd, f), 0.0)
            p_rep, _ = bayes_posterior(post, np.ones(post.shape, dtype=bool), dd, f)
            p_no, _ = bayes_posterior(post, np.zeros(post.shape, dtype=bool), dd, f)
            p_no = np.where(seen[:, None], p_no, post)
            prob = np.concatenate([prob * q, prob * (1.0 - q)], axis=1)
            post = np.concatenate([p_rep, p_no], axis=1)
        expected = np.sum(prob * binary_entropy(post))
        return float(np.sum(binary_entropy(p0)) - expected) / self.n_active
