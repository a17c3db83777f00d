"""The particle belief of a drifting object (SPEC §12.3): ``bayes-drift`` and ``bayes-static``.

The object is represented, as SAROPS represents it, by sample paths (particles) of the
drift model (:mod:`possearch.world.drift`) with weights ``w_i``. The weights are an
intensity (a Poisson point process): ``sum w_i`` is the expected number of objects not yet
located, initially ``targets.count``, and the probability that cell n holds an unlocated
object is ``1 - exp(-sum_{i in n} w_i)``. A scan at time t reads every particle at t (each
carries its own path: nothing is smeared) and multiplies the weight of each particle it sees
by the cell-level likelihood ratio of what it saw (eqs. 1-3 per particle; reports merged per
cell, false alarms F): ``D~ / F`` in a reported cell, ``(1 - D~) / (1 - F)`` (``= 1 - D``)
elsewhere in the sensing area, with the detection probability read at the particle's own
range (the cell's range when the pose is not given). Where a cell's probability exceeds
``tau`` the object is **located**: an estimate made of that cell's particles (weights frozen),
whose position at any later time is their weighted mean then -- it keeps drifting -- and
whose particles leave the unlocated ensemble.

**Resampling** (systematic, from the belief's stream) when the effective sample size of the
unlocated particles falls below ``drift.resample_below`` x particles; the mass is kept. *Our
rule for diversity* (a regularised particle filter, Musso, Oudjane & Le Gland 2001): each
copy of a particle after the first gets a velocity kick from ``N(0, h^2 Sigma_v)`` from then
on, ``Sigma_v`` the weighted covariance of the particles' velocities and ``h = N^(-1/6)``
(Silverman's rule in two dimensions); in a frozen ensemble (``bayes-static``) the kick is a
position shift from ``N(0, h^2 Sigma_x)``.

``bayes-static`` is the same belief with every particle held where it was at ``t_lkp``: a
search planned on where the object was last known to be (the mistake drift models exist to
prevent).

**The reward** (SPEC §12.5), on the belief read at the scan's time: ``detections``
(default), the expected number of detections of the scan ``sum_i w_i D(r_i)`` (the myopic
rule of search theory), or ``entropy``, the expected decrease of the cells' binary entropy
(§3) over the cells the scan sees. A sequence of scans is worth the expected mass detected
at least once, ``sum_i w_i (1 - prod_s (1 - D(r_is)))`` (submodular in the scans). When the
best action's expected detections are below ``planner.transit_below`` x the unlocated mass,
:meth:`ParticleBelief.transit_goal` names the ensemble's weighted mean at each action's scan
time, and the planner flies towards it.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from possearch.belief._particles import (
    NO_TOTALS,
    member_detections,
    scan_misses,
    update_particles,
)
from possearch.belief.base import Capabilities, GridBelief, Params
from possearch.belief.bayes import binary_entropy
from possearch.world._tables import fast_table
from possearch.world.drift import DriftSource, Ensemble, FixedPaths, concat_paths
from possearch.world.grid import Grid
from possearch.world.sensor import Curve, SensorKnowledge, cell_detection, tabulate


@dataclass
class Located:
    """A located object: its particles (their paths and normalised frozen weights)."""

    paths: Ensemble
    weights: NDArray[np.float64]
    time_s: float

    def at(self, t: float) -> NDArray[np.float64]:
        """The estimate's position at time ``t``: the weighted mean of its particles."""
        return self.weights @ self.paths.at(t)


class ParticleBelief(GridBelief):
    """Particles of the drift model with intensity weights (see the module's docstring).

    Parameters
    ----------
    grid, knowledge : the area and what the searcher knows of its sensor (F from
        ``knowledge.false_alarm``: the interval's mid-point)
    curve : the detection curve the belief assumes (``bayes-drift``: the band's mid-point)
    tau : the locating threshold on a cell's probability
    source : the drift's sample paths (:class:`~possearch.world.drift.DriftSource`)
    particles, count : number of particles, expected number of objects
    resample_below : resample when ESS < this x particles
    reward : ``detections`` or ``entropy``
    frozen : every particle held where it was at ``t_lkp`` (``bayes-static``)
    transit_below : the transit rule's threshold (SPEC §12.5)
    mixture : ``particles`` paths of each member of the drift box's bank as one ensemble, the
        members weighted equally (``bayes-drift-mixture``, SPEC §12.4)
    """

    variables: tuple[str, ...] = ("P",)
    #: the belief models motion: it needs a drift scenario (SPEC §12)
    moving = True

    def __init__(
        self,
        grid: Grid,
        knowledge: SensorKnowledge,
        curve: Curve,
        tau: float,
        source: DriftSource,
        particles: int,
        count: int,
        resample_below: float = 0.5,
        reward: str = "detections",
        frozen: bool = False,
        transit_below: float = 1e-4,
        mixture: bool = False,
    ) -> None:
        rows = np.zeros((len(self.variables), grid.n_cells))
        super().__init__(grid, rows, tau, tau, knowledge.max_range_m, knowledge.altitude_m)
        f = float(knowledge.false_alarm)
        if not 0.0 < f < 1.0:
            raise ValueError(f"a particle belief needs 0 < F < 1 (got {f:g})")
        self.knowledge = knowledge
        self.curve = curve
        self.f = f
        self.combined = knowledge.combined
        table = tabulate(curve, self.max_range_m)
        self.table = (table.form, table.ta, table.tb)  # the update's
        fast = fast_table(table)  # the rewards' (the same curve, faster to read)
        self.reward_table = (fast.form, fast.ta, fast.tb)
        self.source = source
        self.n_particles = int(particles)
        self.count = int(count)
        self.resample_below = float(resample_below)
        self.reward = reward
        self.frozen = frozen
        self.transit_below = float(transit_below)
        #: ``bayes-drift-mixture``: ``particles`` paths of each member of the drift box's bank
        self.mixture = bool(mixture)
        #: the cells' mass is the weights' sum times this (``robust-drift``: 1 / members)
        self.mass_scale = 1.0
        self.located: list[Located] = []
        self.resamplings = 0
        self.time = 0.0
        self.rng = np.random.default_rng(0)
        self.ens: Ensemble | None = None
        self.w = np.zeros(0)
        self.initial: Ensemble | None = None
        self._pos = np.zeros((0, 2))
        self._cells = np.zeros(0, dtype=np.int64)
        self._reported = np.zeros(grid.n_cells, dtype=np.bool_)
        self._ahead: dict[float, tuple[NDArray[np.float64], NDArray[np.int64]]] = {}
        self._ahead_of: Ensemble | None = None  # the ensemble whose reads _ahead holds
        self._one = np.zeros(0, dtype=np.int64)

    # -- the draws ------------------------------------------------------------------------
    def draw(
        self,
        rng: np.random.Generator,
        horizon_s: float,
        exclude: NDArray[np.int64] | None = None,
    ) -> None:
        """Draw the particles from the belief's own stream (SPEC §12.3): paths valid to
        ``horizon_s``; ``exclude``: file trajectories taken by the truth."""
        none = np.zeros(0, dtype=np.int64)
        if self.mixture:  # the bank as one ensemble, its members weighted equally (§12.4)
            base = concat_paths(self.source.bank_particles(rng, self.n_particles, horizon_s))
        else:
            base = self.source.particles(
                rng, self.n_particles, horizon_s, none if exclude is None else exclude
            )
        if self.frozen:
            base = FixedPaths(base.at(self.source.t_lkp))
        self.rng = rng
        self.ens = Ensemble.of(base)
        self.initial = self.ens
        n = self.ens.n
        self.w = np.full(n, self.count / n)
        self.located = []
        self._read(self.time)

    @property
    def assumed_curve(self) -> Curve:
        return self.curve

    @property
    def reward_kind(self) -> str:
        return "checking"  # not a decrease of the map's uncertainty: no uncertainty bound

    def declare(self) -> Capabilities:
        return Capabilities(False, "checking", moving=True)

    @property
    def mass(self) -> float:
        """The expected number of objects not yet located."""
        return float(np.sum(self.w))

    # -- the map at the belief's time ---------------------------------------------------------
    def _read(self, t: float) -> None:
        self._pos, self._cells = self._lookup(t)
        self._refresh()

    def _refresh(self) -> None:
        """The cell map ``P`` and its summaries from the weights at the belief's time."""
        g = self.grid
        ok = self._cells >= 0
        m = np.bincount(self._cells[ok], weights=self.w[ok], minlength=g.n_cells)
        if self.mass_scale != 1.0:
            m = m * self.mass_scale  # type: ignore[assignment]
        self.state[0] = -np.expm1(-m)
        self.u_sum = float(np.sum(binary_entropy(self.state[0, g.active])))
        self._mark_estimates()

    def _mark_estimates(self) -> None:
        """The estimate flags at the belief's time: the cells the located objects are in."""
        g = self.grid
        mask = np.zeros(g.n_cells, dtype=bool)
        if self.located:
            cells = g.active_cell_of(*self.estimates_at(self.time).T)
            mask[cells[cells >= 0]] = True
        self.estimate_mask = mask
        self.n_estimates = len(self.located)

    def predict(self, t0: float, t1: float) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Read every particle at ``t1`` (SPEC §11.1, §12.3): the paths are the prediction.
        Returns the cells whose estimate flag changed (located objects that drifted into
        or out of a cell)."""
        before = self.estimate_mask
        self.time = float(t1)
        self._read(self.time)
        changed = np.flatnonzero(before != self.estimate_mask)
        return changed.astype(np.int64), self.estimate_mask[changed]

    def positions(self, t: float | None = None) -> NDArray[np.float64]:
        """The particles' positions at ``t`` (default: the belief's time)."""
        assert self.ens is not None
        return self._pos.copy() if t is None or t == self.time else self.ens.at(t)

    def estimates_at(self, t: float) -> NDArray[np.float64]:
        """The located objects' positions at time ``t``, shape ``(n_located, 2)``."""
        if not self.located:
            return np.zeros((0, 2))
        return np.array([e.at(t) for e in self.located])

    def weighted_mean(self, t: float) -> tuple[float, float]:
        """The unlocated ensemble's weighted mean position at ``t`` (the datum)."""
        total = float(np.sum(self.w))
        if not total > 0.0:
            total = 1.0
        x, y = self.w @ self._read_at(t)[0] / total
        return float(x), float(y)

    def datum(self, t: float) -> tuple[float, float]:
        return self.weighted_mean(t)

    def region(self, t: float, level: float) -> NDArray[np.int64]:
        """The fewest cells holding ``level`` of the unlocated mass at ``t`` (cells by mass,
        largest first; ties in cell order); the cells outside S hold no mass."""
        pos, cells = self._read_at(t)
        ok = cells >= 0
        m = np.bincount(cells[ok], weights=self.w[ok], minlength=self.grid.n_cells)
        total = float(m.sum())
        if not total > 0.0:
            return np.zeros(0, dtype=np.int64)
        order = np.argsort(-m, kind="stable")
        cum = np.cumsum(m[order])
        k = int(np.searchsorted(cum, level * total - 1e-12 * total)) + 1
        return np.sort(order[: min(k, order.size)]).astype(np.int64)

    # -- the update ---------------------------------------------------------------------------
    def update_reports(
        self,
        cells: NDArray[np.int64],
        ranges: NDArray[np.float64],
        report_cells: NDArray[np.int64],
        pose: tuple[float, float] | None = None,
    ) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Apply one scan at the belief's time (SPEC §12.3): per-particle likelihood ratios,
        then locating and resampling. Reports outside the sensing area are ignored.
        Returns the cells whose estimate flag changed (the located objects' cells now)."""
        g = self.grid
        cells = np.asarray(cells, dtype=np.int64)
        if pose is None:  # no pose: the particle's cell's range stands in for its own
            self._update_by_cell(cells, np.asarray(ranges, dtype=np.float64), report_cells)
        else:
            rep = self._reported
            rc = np.asarray(report_cells, dtype=np.int64)
            rep[rc] = True
            form, ta, tb = self.table
            update_particles(
                self.w,
                self._pos,
                self._cells,
                rep,
                float(pose[0]),
                float(pose[1]),
                g.form,
                self.max_range_m,
                self.altitude_m,
                form,
                ta,
                tb,
                self.f,
                self.combined,
            )
            rep[rc] = False
        before = self.estimate_mask.copy()
        self._locate(cells)
        self._maybe_resample()
        self._refresh()
        changed = np.flatnonzero(before != self.estimate_mask)
        return changed.astype(np.int64), self.estimate_mask[changed]

    def _update_by_cell(self, cells, ranges, report_cells) -> None:
        slot = np.full(self.grid.n_cells, -1, dtype=np.int64)
        slot[cells] = np.arange(cells.size)
        ok = self._cells >= 0
        idx = np.flatnonzero(ok)
        s = slot[self._cells[idx]]
        seen = idx[s >= 0]
        r = ranges[s[s >= 0]]
        d = self.curve(r)
        d = np.where(r <= self.max_range_m, d, 0.0)
        dt = cell_detection(d, self.f, self.knowledge.detection_model)
        rep = np.isin(self._cells[seen], report_cells)
        factor = np.where(rep, dt / self.f, (1.0 - dt) / (1.0 - self.f))
        if self.combined:
            factor = np.where(rep, factor, 1.0 - d)
        self.w[seen] *= factor

    def _locate(self, cells: NDArray[np.int64]) -> None:
        """Locate an object in each scanned cell whose probability exceeds tau."""
        ok = self._cells >= 0
        m = np.bincount(self._cells[ok], weights=self.w[ok], minlength=self.grid.n_cells)
        if self.mass_scale != 1.0:
            m = m * self.mass_scale  # type: ignore[assignment]
        p = -np.expm1(-m[cells])
        hit = cells[p > self.tau]
        for c in hit.tolist():
            idx = np.flatnonzero((self._cells == c) & (self.w > 0.0))
            if idx.size == 0:  # pragma: no cover - a cell above tau holds mass
                continue
            assert self.ens is not None
            wts = self.w[idx] / float(np.sum(self.w[idx]))
            self.located.append(Located(self.ens.take(idx), wts, self.time))
            self.w[idx] = 0.0

    def ess(self) -> float:
        """The effective sample size of the unlocated particles, ``(sum w)^2 / sum w^2``."""
        s2 = float(np.dot(self.w, self.w))
        return self.mass**2 / s2 if s2 > 0.0 else 0.0

    def _maybe_resample(self) -> None:
        n = self.w.size
        total = self.mass
        if not total > 0.0 or self.ess() >= self.resample_below * n:
            return
        assert self.ens is not None
        idx = systematic(self.w / total, n, self.rng)
        ens = self.ens.take(idx)
        dup = np.zeros(n, dtype=bool)
        dup[1:] = idx[1:] == idx[:-1]  # systematic resampling keeps copies together
        if dup.any():
            h = n ** (-1.0 / 6.0)  # Silverman's rule, two dimensions
            wn = self.w / total
            if self.frozen:
                cov = _weighted_cov(self._pos, wn)
                kick = self.rng.multivariate_normal(
                    np.zeros(2),
                    h * h * cov,
                    int(dup.sum()),
                    method="cholesky" if _pd(cov) else "eigh",
                )
                ens.shift(np.flatnonzero(dup), kick)
            else:
                vel = self.ens.velocity(self.time)
                cov = _weighted_cov(vel, wn)
                kick = self.rng.multivariate_normal(
                    np.zeros(2),
                    h * h * cov,
                    int(dup.sum()),
                    method="cholesky" if _pd(cov) else "eigh",
                )
                ens.kick(np.flatnonzero(dup), self.time, kick)
        self.ens = ens
        self.w = np.full(n, total / n)
        self.resamplings += 1
        self._pos, self._cells = self._lookup(self.time)

    # -- the rewards --------------------------------------------------------------------------
    def _read_at(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """The particles' positions and cells at ``t`` (the belief's own at its time)."""
        if t == self.time:
            return self._pos, self._cells
        return self._lookup(t)

    def _lookup(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """The ensemble read at ``t``, kept while the ensemble is the same object: the paths
        do not depend on the weights, so a scan's update keeps the reads and the next
        decision finds the time it scored one action ahead (a resampling makes a new
        ensemble, and a new cache: a copy of the belief sharing the old one keeps it).
        At most about 2e6 particle reads are kept (64 times of 5 000 particles)."""
        assert self.ens is not None
        if self._ahead_of is not self.ens:
            self._ahead = {}
            self._ahead_of = self.ens
        hit = self._ahead.get(t)
        if hit is not None:
            return hit
        out = self.ens.read(t, self.grid.form)
        if len(self._ahead) >= max(4, min(64, 2_000_000 // max(1, self.ens.n))):
            self._ahead = {}  # a new dict: a copy that shares the old one keeps it
        self._ahead[t] = out
        return out

    def _scan_groups(self, ex, ey, admissible, times):
        """The poses as contiguous arrays, each admissible pose's scan time (default: the
        belief's time) and, per distinct time in increasing order, ``(time, mask)``."""
        ex = np.ascontiguousarray(ex, dtype=np.float64)
        ey = np.ascontiguousarray(ey, dtype=np.float64)
        admissible = np.ascontiguousarray(admissible, dtype=np.bool_)
        if times is None:
            when = np.full(ex.shape, self.time)
            return ex, ey, when, [(self.time, admissible)] if admissible.any() else []
        when = np.asarray(times, dtype=np.float64)
        distinct = sorted(set(when[admissible].tolist()))
        return ex, ey, when, [(t, admissible & (when == t)) for t in distinct]

    def rewards_at(
        self,
        ex: NDArray[np.float64],
        ey: NDArray[np.float64],
        admissible: NDArray[np.bool_],
        times: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """The reward of one scan at each pose ``(ex[a], ey[a])`` made at ``times[a]``
        (default: the belief's time), on the belief read at that time; 0 where not
        admissible."""
        ex, ey, _, groups = self._scan_groups(ex, ey, admissible, times)
        out = np.zeros(ex.shape[0])
        for t, sel in groups:
            pos, cells = self._read_at(t)
            if self.reward == "entropy":
                out[sel] = [
                    self._entropy_gain(pos, cells, x, y)
                    for x, y in zip(ex[sel].tolist(), ey[sel].tolist(), strict=True)
                ]
                continue
            form, ta, tb = self.reward_table
            if self._one.size != self.w.size:
                self._one = np.zeros(self.w.size, dtype=np.int64)  # one member: them all
            sums = member_detections(self.w, pos, cells, self._one, 1, ex, ey, sel,
                                     self.grid.form, self.max_range_m, self.altitude_m, form,
                                     ta, tb, NO_TOTALS)  # fmt: skip
            out += sums[:, 0]
        return out

    def _seen(self, pos, cells, x: float, y: float) -> tuple[NDArray[np.int64], NDArray]:
        """The particles a scan from ``(x, y)`` sees (its cell in the sensing area, weight
        > 0) and their detection probabilities."""
        g = self.grid
        idx = np.flatnonzero((cells >= 0) & (self.w > 0.0))
        c = cells[idx]
        centre = g.cell_centre(c)
        alt2 = self.altitude_m**2
        rc = np.sqrt((centre[:, 0] - x) ** 2 + (centre[:, 1] - y) ** 2 + alt2)
        keep = rc <= self.max_range_m
        idx = idx[keep]
        r = np.sqrt((pos[idx, 0] - x) ** 2 + (pos[idx, 1] - y) ** 2 + alt2)
        d = np.where(r <= self.max_range_m, self.curve(r), 0.0)
        return idx, d

    def _entropy_gain(self, pos, cells, x: float, y: float) -> float:
        """Expected decrease of the binary entropy of the cells a scan sees (SPEC §12.5's
        alternative): per cell with mass m, ``m_miss = sum w (1 - D)`` and ``m_rep = sum w
        D~ / F``; a report has probability ``q = 1 - (1 - F) exp(-sum w D)`` (Poisson)."""
        idx, d = self._seen(pos, cells, x, y)
        if idx.size == 0:
            return 0.0
        c = cells[idx]
        u, inv = np.unique(c, return_inverse=True)
        w = self.w[idx]
        dt = cell_detection(d, self.f, self.knowledge.detection_model)
        m = np.bincount(inv, weights=w)
        m_miss = np.bincount(inv, weights=w * (1.0 - d))
        m_rep = np.bincount(inv, weights=w * dt / self.f)
        q = 1.0 - (1.0 - self.f) * np.exp(-np.bincount(inv, weights=w * d))
        h0 = binary_entropy(-np.expm1(-m))
        h1 = q * binary_entropy(-np.expm1(-m_rep)) + (1.0 - q) * binary_entropy(-np.expm1(-m_miss))
        return float(np.sum(h0 - h1)) / self.n_active

    def reward_of_scans(
        self,
        scans,
        times: list[float] | None = None,
        poses: list[tuple[float, float]] | None = None,
    ) -> float:
        """A sequence of scans: the expected mass detected at least once,
        ``sum_i w_i (1 - prod_s (1 - D(r_is)))``, each scan on the particles read at its time;
        without poses, each particle's cell's range from the scan's sensing area."""
        miss = self.sequence_misses(scans, times, poses, self.reward_table, self.curve)
        return float(np.dot(self.w, 1.0 - miss))

    def sequence_misses(self, scans, times, poses, table, curve) -> NDArray[np.float64]:
        """Per particle: ``prod_s (1 - D(r_is))`` over a sequence of scans (the curve ``curve``
        with its compiled ``table``), each on the particles read at the scan's time; without
        poses, each particle's cell's range from the scan's sensing area stands in."""
        miss = np.ones(self.w.size)
        form, ta, tb = table
        g = self.grid.form
        for j, (cells, ranges) in enumerate(scans):
            t = self.time if times is None else float(times[j])
            pos, pcells = self._read_at(t)
            if poses is not None:
                x, y = float(poses[j][0]), float(poses[j][1])
                args = (g, self.max_range_m, self.altitude_m, form, ta, tb)
                scan_misses(miss, self.w, pos, pcells, x, y, *args)
                continue
            slot = np.full(self.grid.n_cells, -1, dtype=np.int64)
            slot[np.asarray(cells, dtype=np.int64)] = np.arange(len(cells))
            ok = np.flatnonzero((pcells >= 0) & (self.w > 0.0))
            s = slot[pcells[ok]]
            idx = ok[s >= 0]
            r = np.asarray(ranges, dtype=np.float64)[s[s >= 0]]
            miss[idx] *= 1.0 - np.where(r <= self.max_range_m, curve(r), 0.0)
        return miss

    def transit_goal(
        self, rewards: NDArray[np.float64], times: NDArray[np.float64]
    ) -> NDArray[np.float64] | None:
        """SPEC §12.5's transit rule: when the best reward is below ``transit_below`` x the
        unlocated mass, the ensemble's weighted mean at each action's scan time, shape
        ``(n_actions, 2)`` (the planner flies the admissible action whose end pose is nearest
        it); None otherwise. With the entropy reward, the rule compares the expected
        detections of the same scans."""
        total = self.mass
        if not total > 0.0 or float(np.max(rewards, initial=0.0)) >= self.transit_below * total:
            return None
        return self.means_at(times)

    def means_at(self, times: NDArray[np.float64]) -> NDArray[np.float64]:
        """The weighted mean of the unlocated particles at each of ``times``, ``(n, 2)``."""
        out = np.empty((times.size, 2))
        for t in np.unique(times).tolist():
            out[times == t] = self.weighted_mean(t)
        return out

    def copy(self) -> ParticleBelief:
        """A snapshot: its weights, maps and random stream (a copy of the generator: the
        copy's resampling draws what the original's would, and leaves the original's stream
        where it is)."""
        other = copy.copy(self)
        other.rng = copy.deepcopy(self.rng)
        other.state = self.state.copy()
        other.estimate_mask = self.estimate_mask.copy()
        other.w = self.w.copy()
        other.located = list(self.located)
        other._reported = np.zeros_like(self._reported)
        return other

    def maps(self) -> dict[str, NDArray[np.float64]]:
        return {"P": self.state[0]}

    # -- the NumPy science of a cell (GridBelief's abstract face; the cell-level view) ------
    def params(self, ranges: NDArray[np.float64]) -> Params:
        d = np.where(ranges <= self.max_range_m, self.curve(ranges), 0.0)
        return (d,)

    def posterior(self, state, report, params):
        """A cell whose particles all lie at the cell's range: its mass times the ratio."""
        (d,) = params
        m = -np.log1p(-np.minimum(state[0], 1.0 - 1e-16))
        dt = cell_detection(d, self.f, self.knowledge.detection_model)
        ratio = np.where(report, dt / self.f, (1.0 - dt) / (1.0 - self.f))
        return (-np.expm1(-m * ratio))[None, :], np.zeros(state.shape[1], dtype=bool)

    def uncertainty(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return binary_entropy(state[0])

    def presence(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return state[0]

    def expected_uncertainty(self, state, params):
        (d,) = params
        p = state[0]
        q = p * cell_detection(d, self.f, self.knowledge.detection_model) + (1 - p) * self.f
        rep, _ = self.posterior(state, np.ones(p.size, dtype=bool), params)
        miss, _ = self.posterior(state, np.zeros(p.size, dtype=bool), params)
        return q * binary_entropy(rep[0]) + (1.0 - q) * binary_entropy(miss[0])


def systematic(p: NDArray[np.float64], n: int, rng: np.random.Generator) -> NDArray[np.int64]:
    """Systematic resampling: ``n`` indices of ``p`` (sums to 1), one uniform draw."""
    u = (rng.random() + np.arange(n)) / n
    c = np.cumsum(p)
    c[-1] = 1.0
    return np.minimum(np.searchsorted(c, u, side="right"), p.size - 1).astype(np.int64)


def _weighted_cov(x: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray[np.float64]:
    mean = w @ x
    dx = x - mean
    return (dx * w[:, None]).T @ dx


def _pd(cov: NDArray[np.float64]) -> bool:
    return bool(np.all(np.linalg.eigvalsh(cov) > 1e-300))
