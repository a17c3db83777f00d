"""Possibility maps for a sensor with one fixed but unknown curve in the band (SPEC §10.8).

The paper's update (eqs. 10-13) takes, scan by scan, the most favourable detection
probability of the band: a product of per-scan maxima, as if the curve changed between
scans. A real sensor has one curve. :class:`ProfileMap` keeps, per cell, the
log-likelihood of all its observations under presence for each curve ``D_t`` of a family
spanning the band (t = 0..1 on ``profile_points`` values) and under absence, and takes the
maximum of the product (the profile likelihood):

    L1(n, t) = sum_k [z_k log q_t(d_k) + (1 - z_k) log(1 - q_t(d_k))],  q_t = D_t + F (1 - D_t)
    L0(n)    = sum_k [z_k log F + (1 - z_k) log(1 - F)]
    Lambda_n = max_t exp(L1(n, t) - L0(n)) * Pi1_0 / Pi0_0
    Pi1 = min(1, Lambda_n),  Pi0 = min(1, 1 / Lambda_n)

With an interval F, F is profiled the same way on ``profile_fa_points`` values (presence
maximises over (t, F), absence over F). A zero-width band gives Bayes' odds. The prior
enters as the starting log-likelihoods ``log Pi1_0``, ``log Pi0_0`` (eqs. 8-9 of the prior
interval, SPEC §10.3).

:class:`SharedMap` assumes one t (and F) for the whole map: with ``M(n, k) = max(L1(n, k),
L0(n, f))`` and ``S(k) = sum_n M(n, k)``, ``log Pi1_n = max_k [S(k) - M(n, k) + L1(n, k)] -
max S``, ``log Pi0_n = max_k [S(k) - M(n, k) + L0(n, f)] - max S``; ``exp(S - max S)`` is
the possibility of each band position, reported per step. Its reward looks at one cell at
a time: the cell's own term of S changes, the other cells' evidence ``W = S - M`` is held.

State rows: ``L1`` (n_t x n_f, k = j n_f + f), ``L0`` (n_f), for the shared map ``M``
(n_t x n_f, each cell's own term at the last refresh; ``W`` is computed from it and the
map's ``coupling``, the refresh's S), then ``Pi1`` and ``Pi0``; the array is
Fortran-ordered so that a cell's rows are contiguous for the kernels.

The shared map's refresh visits only the cells it has seen (or that a prior made
informative): a cell of the ignorance prior never observed adds an exact zero to S and has
``Pi1 = Pi0 = 1``, so the refresh costs what has been observed and not what the area holds,
and gives bit-for-bit the values of a loop over every cell (see ``shared_refresh``).
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr

from possearch.belief._forms import ProfileForm
from possearch.belief._profile_kernels import shared_refresh
from possearch.belief.base import CompiledBelief, GridBelief, Params
from possearch.belief.possibilistic import band_form, interval_possibilities, pair_table
from possearch.world._tables import (
    HERMITE_NODES_PER_SIGMA,
    MAX_TABLE,
    NO_ARRAY,
    Hermite,
    hermite_table,
)
from possearch.world.grid import Grid
from possearch.world.sensor import (
    Band,
    GaussianCurve,
    SensorKnowledge,
    band_member,
    gaussian_nodes,
)

FAMILIES = ("mixture", "parameters")


def member_curves(band: Band, a: GaussianCurve | None, b: GaussianCurve | None, ts, family: str,
                  max_range_m: float) -> list:  # fmt: skip
    """The family's curves at band positions ``ts`` (SPEC §10.4)."""
    return list(_members(band, a, b, tuple(float(t) for t in ts), family, float(max_range_m)))


# Every mission of a Monte Carlo run builds the same members and tables (10-20 ms a belief on
# the paper grid, against a 1-2 ms step): they are kept per sensor knowledge. The curves are
# frozen dataclasses; the tables are read, never written, by the kernels.
@functools.lru_cache(maxsize=16)
def _members(band: Band, a: GaussianCurve | None, b: GaussianCurve | None, ts: tuple,
             family: str, max_range_m: float) -> tuple:  # fmt: skip
    if family == "parameters":
        assert a is not None and b is not None
        return tuple(band_member(a, b, t, "parameters", max_range_m) for t in ts)
    return tuple(band.member(t) for t in ts)


#: nodes per sigma of the log-likelihood tables (error below 1e-10, see loglik_table)
LOGLIK_NODES_PER_SIGMA = 200


def gaussian_parts(
    curve: GaussianCurve, r: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Eq. 18 at ranges r: ``(D, 1 - D, dD/dr)``, the complement without cancellation."""
    z = (curve.mu_m - r) / curve.sigma_m
    return ndtr(z), ndtr(-z), -np.exp(-0.5 * z * z) / (np.sqrt(2.0 * np.pi) * curve.sigma_m)


def log_or_minus_inf(x: NDArray[np.float64]) -> NDArray[np.float64]:
    with np.errstate(divide="ignore"):
        return np.log(x)


def logs_to_possibilities(
    a1: NDArray[np.float64], a0: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(Pi1, Pi0)`` from log-possibilities (normalised so the larger is 1)."""
    top = np.maximum(a1, a0)
    ok = top > -np.inf
    safe = np.where(ok, top, 0.0)
    with np.errstate(invalid="ignore"):
        p1 = np.where(ok, np.exp(a1 - safe), 1.0)
        p0 = np.where(ok, np.exp(a0 - safe), 1.0)
    return p1, p0


@functools.lru_cache(maxsize=16)
def _loglik_table(family: str, a: GaussianCurve, b: GaussianCurve, members: tuple, ts: tuple,
                  fa: float, combined: bool,
                  max_range_m: float) -> tuple[Hermite, NDArray[np.float64]] | None:  # fmt: skip
    """:meth:`ProfileMap.loglik_table` of the given knowledge (cached: see ``_members``)."""
    sigma = min(a.sigma_m, b.sigma_m)
    h = sigma / LOGLIK_NODES_PER_SIGMA
    n = int(np.ceil(max_range_m / h)) + 2
    n_t = len(ts)
    if n * 4 * n_t > MAX_TABLE * 4:
        return None
    r = np.arange(n, dtype=np.float64) * h
    if family == "parameters":
        parts = [gaussian_parts(c, r) for c in members]
    else:
        pa, pb = gaussian_parts(a, r), gaussian_parts(b, r)
        if np.any(pa[0] > pb[0]) and np.any(pb[0] > pa[0]):
            return None  # crossing curves: lo and hi have kinks
        if np.any(pa[0] > pb[0]):
            pa, pb = pb, pa
        parts = [tuple((1.0 - t) * x + t * y for x, y in zip(pa, pb, strict=True)) for t in ts]
    table = np.empty((n, 4 * n_t))
    with np.errstate(divide="ignore", invalid="ignore"):
        for j, (d, dc, slope) in enumerate(parts):
            q = d + fa * dc if combined else d  # D + F (1 - D)
            qc = dc * (1.0 - fa) if combined else dc  # 1 - q
            qs = slope * (1.0 - fa) if combined else slope
            table[:, 4 * j] = np.log(q)
            table[:, 4 * j + 1] = qs / q * h
            table[:, 4 * j + 2] = np.log(qc)
            table[:, 4 * j + 3] = -qs / qc * h
    if not np.all(np.isfinite(table)):
        return None
    return Hermite(h), table


class ProfileMap(GridBelief):
    """Per-cell profile likelihood over the band (``possibilistic-profile``, SPEC §10.8).

    Parameters
    ----------
    grid, sensor, tau, zeta, prior : as :class:`PossibilisticMap`
    family : ``"mixture"`` or ``"parameters"`` (the curves the searcher assumes)
    points : band positions profiled (t = 0, 1/(points-1), ..., 1)
    fa_points : F values profiled when ``fa_lo < fa_hi``
    curves : the band's two eq. 18 curves, needed by the parameters family
    reward : ``"hypothesis"`` (eq. 17) or ``"checking"`` (docs/robust.md)
    """

    shared = False

    def __init__(
        self,
        grid: Grid | int,
        sensor: SensorKnowledge,
        tau: float = 0.8,
        zeta: float = 0.8,
        prior: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
        family: str = "mixture",
        points: int = 21,
        fa_points: int = 5,
        curves: tuple[GaussianCurve, GaussianCurve] | None = None,
        reward: str = "hypothesis",
    ) -> None:
        if family not in FAMILIES:
            raise ValueError(f"unknown profile family {family!r}")
        if family == "parameters" and curves is None:
            raise ValueError("the parameters family needs the band's two eq. 18 curves")
        self.sensor = sensor
        band = self.band = sensor.require_band()
        self.family = family
        self.curves = curves
        self.fa_lo, self.fa_hi = float(sensor.fa_lo), float(sensor.fa_hi)  # type: ignore[arg-type]
        self.detection_model = sensor.detection_model
        self.reward = reward
        self.ts = np.linspace(0.0, 1.0, int(points))
        n_f = 1 if self.fa_lo == self.fa_hi else int(fa_points)
        self.fas = (
            np.array([self.fa_lo])
            if n_f == 1
            else self.fa_lo + np.arange(n_f) * (self.fa_hi - self.fa_lo) / (n_f - 1)
        )
        self.n_t, self.n_f = len(self.ts), n_f
        self.nk = self.n_t * self.n_f
        n = grid.n_cells if isinstance(grid, Grid) else int(grid)
        if prior is None:
            l1 = np.zeros(n)
            l0 = np.zeros(n)
        else:
            p1, p0 = interval_possibilities(*prior)
            l1, l0 = log_or_minus_inf(p1), log_or_minus_inf(p0)
        rows = [np.repeat(l1[None], self.nk, 0), np.repeat(l0[None], self.n_f, 0)]
        #: the shared map's S at its last refresh: finite sums, -inf counts, their total (§10.8)
        self.coupling = np.zeros(2 * self.nk + 1 if self.shared else 0)
        if self.shared:
            rows.append(np.zeros((self.nk, n)))
        p1, p0 = logs_to_possibilities(l1, l0)
        initial = np.vstack([*rows, p1[None], p0[None]])
        super().__init__(grid, initial, tau, zeta, sensor.max_range_m, sensor.altitude_m)
        self.state = np.asfortranarray(self.state)
        a, b = curves if curves is not None else (None, None)
        self.members = member_curves(band, a, b, self.ts, family, self.max_range_m)

    @property
    def reward_kind(self) -> str:
        return self.reward

    # -- compiled -------------------------------------------------------------------------
    def kernel_form(self) -> tuple[ProfileForm, NDArray, NDArray, NDArray]:
        band = band_form(self.band, self.max_range_m)
        pair: Hermite | None = None
        members: Hermite | None = None
        loglik: Hermite | None = None
        found = self.loglik_table()
        if found is not None:
            loglik, tt = found
        elif self.family == "parameters":
            h = min(c.sigma_m for c in self.members) / HERMITE_NODES_PER_SIGMA
            members, tt = hermite_table([gaussian_nodes(c) for c in self.members], h,
                                        self.max_range_m)  # fmt: skip
        else:
            tt = NO_ARRAY
            found = pair_table(self.band, self.max_range_m)
            if found is not None:
                pair, tt = found
        form = ProfileForm(
            band.form,  # type: ignore[arg-type]  # a Mix, by construction
            loglik,
            members,
            pair,
            self.n_t,
            self.n_f,
            self.fa_lo,
            self.fa_hi,
            self.detection_model == "combined",
            self.zeta,
            self.reward == "checking",
            self.shared,
            self.coupling,
        )
        return form, band.ta, band.tb, tt

    def loglik_table(self) -> tuple[Hermite, NDArray[np.float64]] | None:
        """Hermite nodes of ``log q_j`` and ``log(1 - q_j)`` for every member (columns 4j,
        4j + 2, with slopes), from exact values and slopes of eq. 18, or None.

        With nodes every ``sigma / LOGLIK_NODES_PER_SIGMA`` the interpolation error of a
        log-likelihood is below 1e-10 (tested against the exact NumPy reference). Made
        only for a precise F and eq. 18 curves (for the mixture family: two that do not
        cross, so that ``lo`` and ``hi`` are smooth); otherwise the kernels evaluate the
        curves and take the logarithms per scan (exact, slower).
        """
        if self.n_f != 1 or self.curves is None:
            return None
        return _loglik_table(self.family, *self.curves, tuple(self.members), tuple(self.ts),
                             self.fa_lo, self.detection_model == "combined",
                             self.max_range_m)  # fmt: skip

    def copy(self) -> GridBelief:
        other = super().copy()
        other.state = np.asfortranarray(other.state)
        return other

    # -- the NumPy reference -----------------------------------------------------------------
    def params(self, ranges: NDArray[np.float64]) -> Params:
        """``q[k]``: the cell-level probability of a report under presence with (t, F)_k."""
        d = np.stack([np.asarray(c(ranges), dtype=np.float64) for c in self.members])  # (T, n)
        q = np.empty((self.nk, ranges.shape[0]))
        for f, fa in enumerate(self.fas):
            q[f :: self.n_f] = d + fa * (1.0 - d) if self.detection_model == "combined" else d
        return (q,)

    def _loglik(self, q: NDArray[np.float64], report: NDArray[np.bool_]) -> NDArray[np.float64]:
        with np.errstate(divide="ignore"):
            return np.where(report, np.log(q), np.log1p(-q))

    def _logs(
        self, state: NDArray[np.float64], report: NDArray[np.bool_], params: Params
    ) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
        """New L1, L0 and the log-possibilities before (A1, A0) and after (A1', A0')."""
        (q,) = params
        nk, nf = self.nk, self.n_f
        l1, l0 = state[:nk], state[nk : nk + nf]
        fa = np.broadcast_to(self.fas[:, None], l0.shape)
        new1 = l1 + self._loglik(q, report[None])
        new0 = l0 + self._loglik(fa, report[None])
        w = self.evidence(state) if self.shared else np.zeros_like(l1)
        l0k = np.tile(l0, (self.n_t, 1))  # L0 of F_f at every k = j n_f + f
        n0k = np.tile(new0, (self.n_t, 1))
        return (
            new1,
            new0,
            np.vstack([(w + l1).max(0), (w + l0k).max(0)]),
            (w + new1).max(0),
            (w + n0k).max(0),
        )

    def posterior(
        self, state: NDArray[np.float64], report: NDArray[np.bool_], params: Params
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        new1, new0, _, a1, a0 = self._logs(state, report, params)
        impossible = np.maximum(a1, a0) == -np.inf
        p1, p0 = logs_to_possibilities(a1, a0)
        out = state.copy()
        nk, nf = self.nk, self.n_f
        out[:nk] = np.where(impossible, state[:nk], new1)
        out[nk : nk + nf] = np.where(impossible, state[nk : nk + nf], new0)
        out[-2] = np.where(impossible, state[-2], p1)
        out[-1] = np.where(impossible, state[-1], p0)
        return out, impossible

    def uncertainty(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return 1.0 - np.abs(state[-2] - state[-1])

    def presence(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return state[-2] - state[-1]

    def expected_uncertainty(
        self, state: NDArray[np.float64], params: Params
    ) -> NDArray[np.float64]:
        new, _ = self.posterior(state, self.hypothesis(state), params)
        return self.uncertainty(new)

    def cell_gains(self, state: NDArray[np.float64], params: Params) -> NDArray[np.float64]:
        if self.reward != "checking":
            return super().cell_gains(state, params)
        n = self.presence(state)
        before = self._logs(state, np.ones(state.shape[1], dtype=bool), params)[2]
        top = before.max(0)
        parts = []
        for z in (True, False):
            _, _, _, a1, a0 = self._logs(state, np.full(state.shape[1], z), params)
            mass = np.where(np.maximum(a1, a0) > -np.inf, np.exp(np.maximum(a1, a0) - top), 0.0)
            p1, p0 = logs_to_possibilities(a1, a0)
            parts.append((mass, p1 - p0))
        (m1, n1), (m0, n0) = parts
        total = m1 + m0
        with np.errstate(invalid="ignore", divide="ignore"):
            g = (m1 * np.abs(n1 - n) + m0 * np.abs(n0 - n)) / total
        return np.where(total > 0, g, 0.0)

    def maps(self) -> dict[str, NDArray[np.float64]]:
        return {
            "Pi1": self.state[-2],
            "Pi0": self.state[-1],
            "necessity": 1.0 - self.state[-1],
        }

    def evidence(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        """``W = S - M`` (nk, K) of the cells of ``state`` at the last refresh (shared)."""
        nk, nf = self.nk, self.n_f
        m = state[nk + nf : 2 * nk + nf]
        total, n_inf = self.coupling[:nk, None], self.coupling[nk : 2 * nk, None]
        own = m == -np.inf
        others = n_inf - own
        with np.errstate(invalid="ignore"):
            return np.where(others > 0, -np.inf, total - np.where(own, 0.0, m))


class SharedMap(ProfileMap):
    """One band position (and F) for the whole map (``possibilistic-shared``, SPEC §10.8)."""

    shared = True

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.band_log_possibility = np.zeros(self.nk)
        act = self.grid.active
        #: each cell's index among the active cells (the refresh's sums run in that order)
        self._rank = (np.cumsum(act) - 1).astype(np.int64)
        logs = self.state[: self.nk + self.n_f]
        #: active cells whose L1, L0 rows may not all be zero (seen, or a prior's): a mask
        #: and the sorted array the refresh visits
        self._seen = act & np.any(logs != 0.0, axis=0)
        self._touched = np.flatnonzero(self._seen).astype(np.int64)
        self._refresh()

    def _touch(self, cells: NDArray[np.int64]) -> None:
        cells = np.asarray(cells, dtype=np.int64)
        new = np.unique(cells[~self._seen[cells]])
        if new.size:
            self._seen[new] = True
            self._touched = np.insert(self._touched, np.searchsorted(self._touched, new), new)

    def copy(self) -> GridBelief:
        other = super().copy()
        assert isinstance(other, SharedMap)
        other.coupling = self.coupling.copy()
        other._seen = self._seen.copy()  # _touch marks it in place (_touched is replaced)
        if self._formed and self._form is not None:
            form, ta, tb, tt = self._form
            other._form = (form._replace(coupling=other.coupling), ta, tb, tt)
        return other

    def compiled(self) -> CompiledBelief | None:
        """As for every belief, with a copy of the coupling too (the driver owns both)."""
        c = super().compiled()
        if c is None:
            return None
        return c._replace(form=c.form._replace(coupling=self.coupling.copy()))

    def _refresh(
        self, before: NDArray[np.bool_] | None = None
    ) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Recompute the coupling; returns the cells whose estimate flag differs from
        ``before`` (the flags before the scan) and their new flags."""
        form = self.form[0]
        u, n_est, _, _, s = shared_refresh(form, self.state, self._touched, self._rank,
                                           self.n_active, self.tau, self.estimate_mask)  # fmt: skip
        self.u_sum = float(u)
        self.n_estimates = int(n_est)
        top = s.max()
        self.band_log_possibility = s - top if top > -np.inf else s
        if before is None:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool)
        changed = np.nonzero(before != self.estimate_mask)[0].astype(np.int64)
        return changed, self.estimate_mask[changed]

    def update_reports(self, cells, ranges, report_cells, pose=None):
        before = self.estimate_mask.copy()
        super().update_reports(cells, ranges, report_cells)
        self._touch(cells)
        return self._refresh(before)

    def update(self, cells, ranges, report):
        before = self.estimate_mask.copy()
        super().update(cells, ranges, report)
        self._touch(cells)
        return self._refresh(before)

    def band_possibility(self) -> NDArray[np.float64]:
        """The possibility of each band position t: ``max_F exp(S(t, F) - max S)``."""
        with np.errstate(under="ignore"):
            p = np.exp(self.band_log_possibility).reshape(self.n_t, self.n_f)
        return p.max(1)

    def numpy_update(self, cells, ranges, report):
        """The NumPy update of the scanned cells, then the coupling recomputed in NumPy."""
        before = self.estimate_mask.copy()
        old = self.state[:, cells]
        new, impossible = self.posterior(old, report, self.params(ranges))
        self.impossible += int(np.count_nonzero(impossible))
        self.state[:, cells] = new
        self._touch(cells)
        self.numpy_refresh()
        changed = np.nonzero(before != self.estimate_mask)[0].astype(np.int64)
        return changed, self.estimate_mask[changed]

    def numpy_refresh(self) -> None:
        nk, nf = self.nk, self.n_f
        act = self.grid.active
        st = self.state
        l1 = st[:nk][:, act]
        l0k = np.tile(st[nk : nk + nf][:, act], (self.n_t, 1))
        m = np.maximum(l1, l0k)
        inf = m == -np.inf
        finite = np.where(inf, 0.0, m).sum(1)
        n_inf = inf.sum(1)
        self.coupling[:nk], self.coupling[nk : 2 * nk] = finite, n_inf
        self.coupling[2 * nk] = n_inf.sum()
        full_m = st[nk + nf : 2 * nk + nf].copy()
        full_m[:, act] = m
        st[nk + nf : 2 * nk + nf] = full_m
        w = self.evidence(st[:, act])
        p1, p0 = logs_to_possibilities((w + l1).max(0), (w + l0k).max(0))
        full1, full0 = st[-2].copy(), st[-1].copy()
        full1[act], full0[act] = p1, p0
        st[-2], st[-1] = full1, full0
        self.u_sum = float(np.sum(self.uncertainty(st[:, act])))
        self.estimate_mask = self.is_estimate(st) & act
        self.n_estimates = int(np.count_nonzero(self.estimate_mask))
        s = np.where(n_inf > 0, -np.inf, finite)
        self.band_log_possibility = s - s.max() if s.max() > -np.inf else s
