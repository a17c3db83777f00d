"""The possibilistic particle belief of a drift known only as a box (SPEC §12.4):
``possibilistic-drift``.

The drift's current, leeway slopes and wind are known only as intervals (``drift.*_lo`` /
``*_hi``). The belief holds a **bank**: the nominal model moved to each corner of the box
and to its centre, each member with ``drift.particles`` sample paths, and a possibility
``pi_i`` per particle (initially 1). A scan multiplies each particle it sees by the largest,
over the Pd band and the false-alarm interval, of the cell-level likelihood ratio of what it
saw (the upper likelihood of the scan if the object is at particle i):

- a report in its cell: ``D~_hi / F_lo`` (``D~ = D + F (1 - D)``; the ratio falls with F,
  so its largest value over ``[F_lo, F_hi]`` is at ``F_lo``: our reading of "the ratio's
  largest value over it");
- no report, in the sensing area: ``1 - D_lo`` (combined model; the paper's: ``(1 - D_lo) /
  (1 - F_hi)``);

then the bank is normalised so that its largest ``pi`` is 1. With a box of zero width and a
precise curve this is ``bayes-drift``'s update normalised by the largest weight instead of
the sum (tested). A cell's possibility of presence ``Pi1`` is the largest ``pi`` of its
particles over the bank, its possibility of absence ``Pi0`` the largest outside it, its
necessity ``1 - Pi0``; where the necessity exceeds ``tau`` an object is **located** (the
cell's particles, weighted by ``pi``, drift on as its estimate) and leaves the bank. *Our
rule for* ``count > 1``: the bank is normalised again while fewer than ``count`` objects are
located; after the last one it is left as it is. Possibilities are not resampled (a
particle's ``pi`` bounds a likelihood, it is not a share of a mass).

**The reward** (``drift.poss_reward``): ``detection`` (default), the largest over the bank's
members of the ``pi``-weighted mean lower detection probability of the scan, ``sum_i pi_i
D_lo(r_i) / sum_i pi_i`` (the member most in favour of the scan, judged by the curve least in
favour); or ``epistemic``, §4.3's reward on the cell maps (the decrease of ``sum (1 - |Pi1 -
Pi0|)`` after the hypothesised scan: reports where the necessity exceeds zeta). A sequence:
the largest over members of the ``pi``-weighted mass detected at least once.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from possearch.belief._particles import (
    NO_TOTALS,
    cell_possibilities,
    member_detections,
    member_sums,
    update_possibility,
)
from possearch.belief.base import Capabilities
from possearch.belief.particles import Located, ParticleBelief
from possearch.world._tables import fast_table, lower_part
from possearch.world.drift import DriftSource, Ensemble, concat_paths
from possearch.world.grid import Grid
from possearch.world.sensor import Band, SensorKnowledge, tabulate


class PossibilisticDrift(ParticleBelief):
    """SPEC §12.4's belief (see the module's docstring)."""

    variables = ("Pi1", "Pi0")

    def __init__(
        self,
        grid: Grid,
        knowledge: SensorKnowledge,
        band: Band,
        tau: float,
        zeta: float,
        source: DriftSource,
        particles: int,
        count: int,
        reward: str = "detection",
        transit_below: float = 1e-4,
    ) -> None:
        super().__init__(grid, knowledge, band.lo, tau, source, particles, count, 0.0,
                         "detections", False, transit_below)  # fmt: skip
        self.zeta = float(zeta)
        self.state = np.ones((2, grid.n_cells))
        self.band = band
        r = self.max_range_m
        bt = tabulate(band.mid, r)  # the band as a Mix: band_bounds reads (lo, hi)
        self.band_table = (bt.form, bt.ta, bt.tb)
        # read by the rewards only: the lower curve as one table where one part of the band
        # is below the other everywhere (the same values, half the reads)
        lo = lower_part(fast_table(tabulate(band.lo, r)), r)
        self.lo_table = (lo.form, lo.ta, lo.tb)
        self.f_lo = float(knowledge.fa_lo)
        self.f_hi = float(knowledge.fa_hi)  # type: ignore[arg-type]
        if not 0.0 < self.f_lo <= self.f_hi < 1.0:
            raise ValueError("possibilistic-drift needs 0 < F_lo <= F_hi < 1")
        self.poss_reward = reward
        self.member = np.zeros(0, dtype=np.int64)
        self.n_members = 1
        self.located_count = 0

    def declare(self) -> Capabilities:
        return Capabilities(False, "checking", moving=True)

    # -- the draws ------------------------------------------------------------------------
    def draw(self, rng: np.random.Generator, horizon_s: float,
             exclude: NDArray[np.int64] | None = None) -> None:  # fmt: skip
        parts = self.source.bank_particles(rng, self.n_particles, horizon_s)
        self.n_members = len(parts)
        # each member's particles contiguous, in bank order (the rewards' totals need it)
        self.member = np.repeat(np.arange(self.n_members), [p.n for p in parts])
        self.rng = rng
        self.ens = Ensemble.of(concat_paths(parts))
        self.initial = self.ens
        self.w = np.ones(self.ens.n)  # the possibilities pi
        self.located = []
        self.located_count = 0
        self._read(self.time)

    @property
    def mass(self) -> float:
        return float(np.sum(self.w))

    # -- the maps -------------------------------------------------------------------------
    def _refresh(self) -> None:
        """``Pi1`` (the largest pi in the cell), ``Pi0`` (the largest outside it) and the
        summaries, at the belief's time."""
        g = self.grid
        pi1, pi0 = self._cell_maps(self.w, self._cells)
        self.state[0], self.state[1] = pi1, pi0
        self.u_sum = float(np.sum(self.uncertainty(self.state[:, g.active])))
        self._mark_estimates()

    def uncertainty(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return 1.0 - np.abs(state[0] - state[1])

    def presence(self, state: NDArray[np.float64]) -> NDArray[np.float64]:
        return state[0] - state[1]

    def maps(self) -> dict[str, NDArray[np.float64]]:
        return {"Pi1": self.state[0], "Pi0": self.state[1]}

    def datum(self, t: float) -> tuple[float, float]:
        return self.weighted_mean(t)

    # -- the update -----------------------------------------------------------------------
    def update_reports(self, cells, ranges, report_cells, pose=None):
        """Apply one scan (SPEC §12.4); without a pose each particle's cell's range stands in
        for its own (a live scan told without one). Returns the cells whose estimate flag
        changed."""
        g = self.grid
        x, y = pose if pose is not None else g.cell_centre(np.asarray(cells[:1]))[0]
        rep = self._reported
        rc = np.asarray(report_cells, dtype=np.int64)
        rep[rc] = True
        form, ta, tb = self.band_table
        update_possibility(self.w, self._pos, self._cells, rep, float(x), float(y), g.form,
                           self.max_range_m, self.altitude_m, form, ta, tb, self.f_lo,
                           self.f_hi, self.combined)  # fmt: skip
        rep[rc] = False
        before = self.estimate_mask.copy()
        self._normalise()
        self._locate_necessary()
        self._refresh()
        changed = np.flatnonzero(before != self.estimate_mask)
        return changed.astype(np.int64), self.estimate_mask[changed]

    def _normalise(self) -> None:
        if self.located_count >= self.count:
            return
        top = float(self.w.max()) if self.w.size else 0.0
        if top > 0.0:
            self.w /= top

    def _locate_necessary(self) -> None:
        """Locate an object where a cell's necessity ``1 - Pi0`` exceeds tau."""
        while self.located_count < self.count:
            ok = (self._cells >= 0) & (self.w > 0.0)
            if not ok.any():
                return
            _, pi0 = self._cell_maps(self.w, self._cells)
            best = int(np.argmax(np.where(ok, self.w, -1.0)))
            c = int(self._cells[best])
            if 1.0 - pi0[c] <= self.tau:
                return
            inside = (self._cells == c) & (self.w > 0.0)
            idx = np.flatnonzero(inside)
            assert self.ens is not None
            wts = self.w[idx] / float(np.sum(self.w[idx]))
            self.located.append(Located(self.ens.take(idx), wts, self.time))
            self.w[idx] = 0.0
            self.located_count += 1
            self._normalise()

    # -- the rewards ----------------------------------------------------------------------
    def _member_sums(self) -> NDArray[np.float64]:
        return member_sums(self.w, self.member, self.n_members)

    def rewards_at(self, ex, ey, admissible, times=None):
        ex, ey, when, groups = self._scan_groups(ex, ey, admissible, times)
        out = np.zeros(ex.shape[0])
        if self.poss_reward == "epistemic":
            for a in np.flatnonzero(admissible).tolist():
                out[a] = self._epistemic_gain(float(ex[a]), float(ey[a]), float(when[a]))
            return out
        form, ta, tb = self.lo_table
        totals = np.zeros(self.n_members)  # each member's total pi, by the first pass
        denom = None
        for t, sel in groups:
            pos, cells = self._read_at(t)
            ask = totals if denom is None else NO_TOTALS
            sums = member_detections(self.w, pos, cells, self.member, self.n_members, ex, ey,
                                     sel, self.grid.form, self.max_range_m, self.altitude_m,
                                     form, ta, tb, ask)  # fmt: skip
            if denom is None:
                denom = np.maximum(totals, 1e-300)
            out[sel] = np.max(sums[sel] / denom, axis=1)
        return out

    def reward_of_scans(self, scans, times=None, poses=None) -> float:
        """The largest over members of the pi-weighted mass detected at least once by the
        sequence, on the lower curve, per the member's total pi."""
        miss = self.sequence_misses(scans, times, poses, self.lo_table, self.band.lo)
        got = member_sums(self.w * (1.0 - miss), self.member, self.n_members)
        return float(np.max(got / np.maximum(self._member_sums(), 1e-300)))

    def _epistemic_gain(self, x: float, y: float, t: float) -> float:
        """§4.3's reward on the cell maps: the decrease of ``sum (1 - |Pi1 - Pi0|)`` over the
        active cells after the hypothesised scan from ``(x, y)`` at ``t`` (reports where the
        necessity exceeds zeta), per active cell (NumPy)."""
        g = self.grid
        pos, cells = self._read_at(t)
        fov, _ = g.disk(x, y, self.max_range_m, self.altitude_m)
        necessity = self.state[0] - self.state[1]
        rep = np.zeros(g.n_cells, dtype=np.bool_)
        rep[fov[necessity[fov] > self.zeta]] = True
        trial = self.w.copy()
        form, ta, tb = self.band_table
        update_possibility(
            trial,
            pos,
            cells,
            rep,
            x,
            y,
            g.form,
            self.max_range_m,
            self.altitude_m,
            form,
            ta,
            tb,
            self.f_lo,
            self.f_hi,
            self.combined,
        )
        top = float(trial.max())
        if top > 0.0:
            trial /= top
        before = self._maps_u(self.w, cells)
        after = self._maps_u(trial, cells)
        return (before - after) / self.n_active

    def _cell_maps(self, pi, cells) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``Pi1`` and ``Pi0`` per cell. ``Pi0`` is the largest pi outside the cell: the bank's
        largest everywhere but in the cell that holds it (particles outside S count for
        absence: the object may have left the area)."""
        pi1, c, second = cell_possibilities(pi, cells, self.grid.n_cells)
        top = float(pi.max()) if pi.size else 0.0
        pi0 = np.full(self.grid.n_cells, top)
        if c >= 0:
            outside_s = (cells < 0) & (pi > 0.0)
            pi0[c] = max(second, float(pi[outside_s].max()) if outside_s.any() else 0.0)
        return pi1, pi0

    def _maps_u(self, pi: NDArray[np.float64], cells: NDArray[np.int64]) -> float:
        pi1, pi0 = self._cell_maps(pi, cells)
        a = self.grid.active
        return float(np.sum(1.0 - np.abs(pi1[a] - pi0[a])))

    def transit_goal(self, rewards, times):
        """Transit (SPEC §12.5) when the best scan's reward (a detection probability) is
        below ``transit_below``: towards the pi-weighted mean of the bank."""
        if not self.w.any() or float(np.max(rewards, initial=0.0)) >= self.transit_below:
            return None
        return self.means_at(times)

    def _maybe_resample(self) -> None:  # possibilities are not resampled
        return None

    def copy(self) -> PossibilisticDrift:
        other = super().copy()
        return other  # type: ignore[return-value]


class RobustDrift(ParticleBelief):
    """``robust-drift`` (SPEC §12.4): the imprecise-probability answer to the same box,
    Gamma-maximin. The bank of :class:`PossibilisticDrift`, each member a Bayes ensemble of
    its own (§12.3's update; each member's weights sum to ``count``), and the action that
    maximises the *smallest* over the members of the expected detections of its scan (the
    action best in the worst case of the box). *Our rules where the spec is silent*: the cell
    map, the locating and the transit read the members' average (the equal-weights mixture's
    mass, ``sum w / members``); the members are not resampled (a member's weights would mix
    with another's)."""

    def __init__(self, grid: Grid, knowledge: SensorKnowledge, curve, tau: float,
                 source: DriftSource, particles: int, count: int,
                 transit_below: float = 1e-4) -> None:  # fmt: skip
        super().__init__(grid, knowledge, curve, tau, source, particles, count, 0.0,
                         "detections", False, transit_below)  # fmt: skip
        self.member = np.zeros(0, dtype=np.int64)
        self.n_members = 1

    def draw(self, rng: np.random.Generator, horizon_s: float,
             exclude: NDArray[np.int64] | None = None) -> None:  # fmt: skip
        parts = self.source.bank_particles(rng, self.n_particles, horizon_s)
        self.n_members = len(parts)
        self.mass_scale = 1.0 / self.n_members
        self.member = np.repeat(np.arange(self.n_members), [p.n for p in parts])
        self.rng = rng
        self.ens = Ensemble.of(concat_paths(parts))
        self.initial = self.ens
        self.w = np.full(self.ens.n, self.count / self.n_particles)  # each member: count
        self.located = []
        self._read(self.time)

    @property
    def mass(self) -> float:
        return float(np.sum(self.w)) * self.mass_scale

    def rewards_at(self, ex, ey, admissible, times=None):
        """The smallest over the members of the scan's expected detections."""
        ex, ey, _, groups = self._scan_groups(ex, ey, admissible, times)
        out = np.zeros(ex.shape[0])
        form, ta, tb = self.reward_table
        for t, sel in groups:
            pos, cells = self._read_at(t)
            sums = member_detections(self.w, pos, cells, self.member, self.n_members, ex, ey,
                                     sel, self.grid.form, self.max_range_m, self.altitude_m,
                                     form, ta, tb, NO_TOTALS)  # fmt: skip
            out[sel] = np.min(sums[sel], axis=1)
        return out

    def reward_of_scans(self, scans, times=None, poses=None) -> float:
        """The smallest over the members of the mass detected at least once."""
        miss = self.sequence_misses(scans, times, poses, self.reward_table, self.curve)
        got = member_sums(self.w * (1.0 - miss), self.member, self.n_members)
        return float(np.min(got))

    def _maybe_resample(self) -> None:  # members are not resampled (see the class)
        return None
