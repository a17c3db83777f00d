"""The drift of search objects (SPEC §12.1): one motion model for the truth and the belief.

As Stone Soup shares one transition model between its ground-truth simulator and its
predictor, the truth (SPEC §12.2) and the particle beliefs (§12.3) draw their sample paths
from the same :class:`DriftModel`, each from its own random stream. A sample path is
*readable at any time*: :meth:`Ensemble.at` gives every path's position at time ``t``
(seconds since the mission start), so a scan, a planner looking ahead and OSPA each read the
objects at their own time, and nothing is smeared.

**The built-in model** (OpenDrift's Leeway, the US Coast Guard's CASP/SAROPS): an object
starts at ``x0`` drawn around the last known position at ``t_lkp <= 0`` and moves with
``v = c + L``: a current ``c`` drawn once per object, and a leeway ``L`` with a downwind
and a crosswind component (left or right of downwind, chosen at random; a jibe flips the
side at the Poisson rate of ``drift.jibe_per_h``), plus, optionally, a random walk of
diffusivity ``drift.diffusivity_m2s``. The leeway of a category follows OpenDrift's
``Leeway.update`` to the formula (opendrift/models/leeway.py, 2025)::

    downwind  = ((a_d + e_d / 20) U + b_d + e_d / 2) / 100     m/s
    crosswind = ((a_c + e_c / 20) U + b_c + e_c / 2) / 100     m/s

with the slopes ``a`` in % of the wind speed ``U`` (m/s), the offsets ``b`` in cm/s and one
perturbation per object ``e ~ N(0, s)``, ``s`` the category's published standard deviation
in cm/s (or ``100 drift.leeway_sd_ms`` for both components when that key is set); a
downwind draw with ``a_d + e_d / 20 < 0`` is drawn again, as OpenDrift does. The
coefficients are those of :data:`CATEGORIES`.

**Our choices** (documented in docs/drift.md): the side is drawn at random (OpenDrift
alternates odd and even elements); a jibe flips the whole crosswind component (OpenDrift
flips the slope and keeps the offset and the perturbation); "right" is to the right of
downwind (OpenDrift's update moves a positive crosswind to the left; only the asymmetric
categories notice); the random walk is drawn on a time grid of ``drift.diffusion_dt_s``
and read linearly between its nodes.

**An ensemble file** (:func:`read_ensemble`): a CF trajectory netCDF as OpenDrift writes
it, projected to the area's frame and read linearly in time; an element that is
deactivated (stranded) keeps its last position.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from possearch.world._drift import correct_and_locate, leeway_at

#: Leeway categories: (source key, description, downwind slope %, offset cm/s, std cm/s,
#: right crosswind slope, offset, std, left crosswind slope, offset, std).
#: Source: Allen & Plourde (1999), *Review of leeway: field experiments and implementation*,
#: USCG R&D Center report CG-D-08-99, Table; Breivik & Allen (2008), J. Marine Systems 69,
#: as tabulated in OpenDrift's ``opendrift/models/OBJECTPROP.DAT`` (rows PIW-1,
#: LIFE-RAFT-DB-10, LIFE-RAFT-NB-1).
CATEGORIES: dict[str, tuple[Any, ...]] = {
    "piw": ("PIW-1", "person in water, unknown state (mean values)",
            0.96, 0.00, 12.00, 0.54, 0.00, 9.40, -0.54, 0.00, 9.40),
    "life-raft-db": ("LIFE-RAFT-DB-10", "life raft, deep ballast, general (mean values)",
                     3.52, -2.50, 6.10, 0.62, -3.00, 3.50, -0.45, -0.20, 3.60),
    "life-raft-nb": ("LIFE-RAFT-NB-1", "life raft, no ballast, general (mean values)",
                     3.70, 0.00, 12.00, 1.98, 0.00, 9.40, -1.98, 0.00, 9.40),
    "none": ("none", "no leeway: the object moves with the current alone",
             0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
}  # fmt: skip

#: OpenDrift's reference wind of the slope perturbation (m/s)
REFERENCE_WIND_MS = 20.0


class Paths(Protocol):
    """Sample paths readable at any time: ``at(t)`` is ``(n, 2)`` positions (m)."""

    @property
    def n(self) -> int: ...
    def at(self, t: float) -> NDArray[np.float64]: ...
    def take(self, idx: NDArray[np.int64]) -> Paths: ...


@dataclass
class LeewayPaths:
    """Paths of the built-in model in closed form: ``x(t) = x0 + v (t - t0) + cw S(t) +
    walk(t)``, ``S(t)`` the signed time on the initial side (jibes flip it)."""

    t0: float
    x0: NDArray[np.float64]  # (n, 2) positions at t0
    v: NDArray[np.float64]  # (n, 2) current + downwind leeway, m/s
    cw: NDArray[np.float64]  # (n, 2) crosswind leeway on the initial side, m/s
    jibes: NDArray[np.float64]  # (n, K) increasing jibe times, +inf padded
    walk_t: NDArray[np.float64]  # (T,) nodes of the random walk, or empty
    walk: NDArray[np.float64]  # (n, T, 2) the walk at its nodes, or (n, 0, 2)

    @property
    def n(self) -> int:
        return int(self.x0.shape[0])

    def signed_time(self, t: float) -> NDArray[np.float64]:
        """``S(t) = int_t0^t sign(s) ds`` per path (sign +1 on the initial side)."""
        dt = t - self.t0
        if self.jibes.shape[1] == 0:
            return np.full(self.n, dt)
        tj = np.clip(self.jibes, self.t0, max(t, self.t0))
        edges = np.concatenate([np.full((self.n, 1), self.t0), tj, np.full((self.n, 1), t)], 1)
        seg = np.diff(edges, axis=1)
        signs = np.where(np.arange(seg.shape[1]) % 2 == 0, 1.0, -1.0)
        return seg @ signs

    def at(self, t: float) -> NDArray[np.float64]:
        """Every path's position at ``t`` (compiled; :meth:`at_numpy` is the same in NumPy)."""
        out = leeway_at(float(self.t0), self.x0, self.v, self.cw, self.jibes, float(t))
        if self.walk_t.size:
            out += interpolate(self.walk_t, self.walk, t)
        return out

    def at_numpy(self, t: float) -> NDArray[np.float64]:
        dt = t - self.t0
        out = self.x0 + self.v * dt + self.cw * self.signed_time(t)[:, None]
        if self.walk_t.size:
            out += interpolate(self.walk_t, self.walk, t)
        return out

    def take(self, idx: NDArray[np.int64]) -> LeewayPaths:
        return LeewayPaths(self.t0, self.x0[idx], self.v[idx], self.cw[idx], self.jibes[idx],
                           self.walk_t, self.walk[idx])  # fmt: skip


@dataclass
class TablePaths:
    """Paths given at times ``times`` (an ensemble file), read linearly between them; held
    at the first and last position outside the table's clock."""

    times: NDArray[np.float64]  # (T,) increasing
    xy: NDArray[np.float64]  # (n, T, 2)

    @property
    def n(self) -> int:
        return int(self.xy.shape[0])

    def at(self, t: float) -> NDArray[np.float64]:
        return interpolate(self.times, self.xy, t)

    def take(self, idx: NDArray[np.int64]) -> TablePaths:
        return TablePaths(self.times, self.xy[idx])


@dataclass
class FixedPaths:
    """Paths that stand still (``bayes-static``: every particle where it was at ``t_lkp``)."""

    xy: NDArray[np.float64]  # (n, 2)

    @property
    def n(self) -> int:
        return int(self.xy.shape[0])

    def at(self, t: float) -> NDArray[np.float64]:
        return self.xy.copy()

    def take(self, idx: NDArray[np.int64]) -> FixedPaths:
        return FixedPaths(self.xy[idx])


def interpolate(times: NDArray[np.float64], xy: NDArray[np.float64], t: float) -> NDArray:
    """``xy[:, j]`` read linearly at ``t`` between nodes ``times`` (held outside them)."""
    n_t = times.size
    if n_t == 1 or t <= times[0]:
        return xy[:, 0].copy()
    if t >= times[-1]:
        return xy[:, -1].copy()
    j = int(np.searchsorted(times, t, side="right")) - 1
    f = (t - times[j]) / (times[j + 1] - times[j])
    return (1.0 - f) * xy[:, j] + f * xy[:, j + 1]


@dataclass
class Ensemble:
    """Sample paths with the corrections that resampling adds (SPEC §12.3): path i is at
    ``base.at(t) + d_i + u_i (t - tc_i)`` for ``t >= tc_i`` (``u = 0`` until a resampling
    gives a duplicate its own velocity; the correction is continuous at ``tc``)."""

    base: Paths
    d: NDArray[np.float64]
    u: NDArray[np.float64]
    tc: NDArray[np.float64]

    @classmethod
    def of(cls, base: Paths) -> Ensemble:
        n = base.n
        return cls(base, np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(n))

    @property
    def n(self) -> int:
        return self.base.n

    #: a correction was added (a kick or a shift): until then ``at`` is the base's alone
    corrected: bool = False

    def at(self, t: float) -> NDArray[np.float64]:
        out = self.base.at(t)
        if self.corrected:
            out += self.d
            out += self.u * np.maximum(t - self.tc, 0.0)[:, None]
        return out

    def read(self, t: float, g: Any) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """:meth:`at` and each position's active cell on the grid form ``g`` (-1: none),
        the corrections and the cells in one compiled pass (a particle belief reads its
        ensemble at every scan time)."""
        out = self.base.at(t)
        cells = correct_and_locate(out, self.d, self.u, self.tc, float(t), self.corrected, g)
        return out, cells

    def velocity(self, t: float, dt: float = 60.0) -> NDArray[np.float64]:
        """Each path's mean velocity over ``[t, t + dt]`` (m/s)."""
        return (self.at(t + dt) - self.at(t)) / dt

    def take(self, idx: NDArray[np.int64]) -> Ensemble:
        idx = np.asarray(idx, dtype=np.int64)
        return Ensemble(self.base.take(idx), self.d[idx].copy(), self.u[idx].copy(),
                        self.tc[idx].copy(), self.corrected)  # fmt: skip

    def kick(self, idx: NDArray[np.int64], t: float, dv: NDArray[np.float64]) -> None:
        """From time ``t`` on, paths ``idx`` move by ``dv`` more (continuous at ``t``)."""
        self.d[idx] += self.u[idx] * np.maximum(t - self.tc[idx], 0.0)[:, None]
        self.tc[idx] = t
        self.u[idx] += dv
        self.corrected = True

    def shift(self, idx: NDArray[np.int64], dx: NDArray[np.float64]) -> None:
        """Paths ``idx`` displaced by ``dx`` at every time (a frozen ensemble's jitter)."""
        self.d[idx] += dx
        self.corrected = True


@dataclass(frozen=True)
class DriftModel:
    """SPEC §12.1's model with its numbers (built from ``[drift]`` by :func:`model`).

    Positions in the area's frame (m), times in s since the mission start, wind towards
    ``wind_to_deg`` (compass: clockwise from north)."""

    lkp: tuple[float, float]
    lkp_sd_m: float
    t_lkp: float
    current: tuple[float, float]
    current_sd: float
    wind_ms: float
    wind_to_deg: float
    category: str
    leeway_sd_ms: float | None
    jibe_per_h: float
    diffusivity: float
    diffusion_dt_s: float
    #: the downwind slope (%) and the crosswind slopes' magnitude (%) in place of the
    #: category's (None: the category's)
    downwind_slope: float | None = None
    crosswind_slope: float | None = None

    def slopes(self) -> tuple[float, float, float]:
        """``(a_d, a_right, a_left)``: the category's slopes, or the overrides."""
        row = CATEGORIES[self.category]
        a_d = row[2] if self.downwind_slope is None else float(self.downwind_slope)
        if self.crosswind_slope is None:
            return a_d, row[5], row[8]
        return a_d, float(self.crosswind_slope), -float(self.crosswind_slope)

    @property
    def downwind(self) -> NDArray[np.float64]:
        th = math.radians(self.wind_to_deg)
        return np.array([math.sin(th), math.cos(th)])

    @property
    def right(self) -> NDArray[np.float64]:
        """Unit vector to the right of downwind (looking downwind)."""
        th = math.radians(self.wind_to_deg)
        return np.array([math.cos(th), -math.sin(th)])

    def mean_velocity(self) -> NDArray[np.float64]:
        """The drift of an object with no perturbation, averaged over its two sides."""
        row = CATEGORIES[self.category]
        a_d, a_r, a_l = self.slopes()
        b_d, b_r, b_l = row[3], row[6], row[9]
        u = self.wind_ms
        dw = (a_d * u + b_d) / 100.0
        cw = 0.5 * ((a_r * u + b_r) + (a_l * u + b_l)) / 100.0
        return np.asarray(self.current) + dw * self.downwind + cw * self.right

    def draw(self, rng: np.random.Generator, n: int, horizon_s: float) -> LeewayPaths:
        """``n`` independent sample paths valid to time ``horizon_s`` (jibes drawn that far;
        the random walk's nodes reach it)."""
        row = CATEGORIES[self.category]
        a_d, a_r, a_l = self.slopes()
        b_d, s_d = row[3], row[4]
        b_r, s_r, b_l, s_l = row[6], row[7], row[9], row[10]
        if self.leeway_sd_ms is not None:
            s_d = s_r = s_l = 100.0 * self.leeway_sd_ms
        u = self.wind_ms
        x0 = np.asarray(self.lkp) + self.lkp_sd_m * rng.standard_normal((n, 2))
        c = np.asarray(self.current) + self.current_sd * rng.standard_normal((n, 2))
        e_d = s_d * rng.standard_normal(n)
        bad = a_d + e_d / REFERENCE_WIND_MS < 0.0
        while bad.any():  # OpenDrift: no negative downwind slope
            e_d[bad] = s_d * rng.standard_normal(int(np.count_nonzero(bad)))
            bad = a_d + e_d / REFERENCE_WIND_MS < 0.0
        right = rng.random(n) < 0.5
        e_c = np.where(right, s_r, s_l) * rng.standard_normal(n)
        a_c, b_c = np.where(right, a_r, a_l), np.where(right, b_r, b_l)
        dw = ((a_d + e_d / REFERENCE_WIND_MS) * u + b_d + e_d / 2.0) / 100.0
        cw = ((a_c + e_c / REFERENCE_WIND_MS) * u + b_c + e_c / 2.0) / 100.0
        v = c + dw[:, None] * self.downwind
        cwv = cw[:, None] * self.right
        jibes = self._jibes(rng, n, horizon_s)
        walk_t, walk = self._walk(rng, n, horizon_s)
        return LeewayPaths(self.t_lkp, x0, v, cwv, jibes, walk_t, walk)

    def _jibes(self, rng: np.random.Generator, n: int, horizon_s: float) -> NDArray[np.float64]:
        if self.jibe_per_h <= 0.0 or horizon_s <= self.t_lkp:
            return np.zeros((n, 0))
        rate = -math.log(1.0 - self.jibe_per_h) / 3600.0  # OpenDrift: hourly to per second
        t = np.full(n, self.t_lkp)
        cols = []
        while True:
            t = t + rng.exponential(1.0 / rate, n)
            cols.append(t.copy())
            if not (t < horizon_s).any():
                break
        return np.column_stack(cols)

    def _walk(self, rng: np.random.Generator, n: int, horizon_s: float):
        if self.diffusivity <= 0.0:
            return np.zeros(0), np.zeros((n, 0, 2))
        dt = self.diffusion_dt_s
        steps = max(1, int(math.ceil((horizon_s - self.t_lkp) / dt)))
        nodes = self.t_lkp + dt * np.arange(steps + 1)
        # a random walk of diffusivity K: each coordinate's variance grows by 2 K dt
        inc = math.sqrt(2.0 * self.diffusivity * dt) * rng.standard_normal((n, steps, 2))
        walk = np.concatenate([np.zeros((n, 1, 2)), np.cumsum(inc, axis=1)], axis=1)
        return nodes, walk


#: the box's dimensions (SPEC §12.4): (name, the DriftModel field, lo key, hi key, index of a
#: two-component key or None)
BOX = (
    ("current east", "current", "current_lo_ms", "current_hi_ms", 0),
    ("current north", "current", "current_lo_ms", "current_hi_ms", 1),
    ("downwind slope", "downwind_slope", "downwind_slope_lo", "downwind_slope_hi", None),
    ("crosswind slope", "crosswind_slope", "crosswind_slope_lo", "crosswind_slope_hi", None),
    ("wind speed", "wind_ms", "wind_lo_ms", "wind_hi_ms", None),
    ("wind direction", "wind_to_deg", "wind_to_lo_deg", "wind_to_hi_deg", None),
)


def box_dimensions(cfg: Any) -> list[tuple[str, str, int | None, float, float]]:
    """The box's dimensions of nonzero width: (name, field, component, lo, hi)."""
    out = []
    for name, fld, lo_key, hi_key, comp in BOX:
        lo, hi = getattr(cfg, lo_key), getattr(cfg, hi_key)
        if lo is None or hi is None or (isinstance(lo, tuple) and not lo):
            continue
        a, b = (lo[comp], hi[comp]) if comp is not None else (lo, hi)
        if b > a:
            out.append((name, fld, comp, float(a), float(b)))
    return out


def bank(cfg: Any, lkp: tuple[float, float]) -> list[DriftModel]:
    """SPEC §12.4's bank: the nominal model moved to each corner of the box and to its
    centre (the centre first); one member (the nominal) when the box has no width."""
    import itertools

    base = model(cfg, lkp)
    dims = box_dimensions(cfg)
    if not dims:
        return [base]

    def member(values: tuple[float, ...]) -> DriftModel:
        kw: dict[str, Any] = {}
        current = list(base.current)
        for (_, fld, comp, _, _), v in zip(dims, values, strict=True):
            if comp is not None:
                current[comp] = v
            else:
                kw[fld] = v
        kw["current"] = (float(current[0]), float(current[1]))
        return dataclasses.replace(base, **kw)

    centre = member(tuple(0.5 * (lo + hi) for _, _, _, lo, hi in dims))
    corners = [member(c) for c in itertools.product(*[(lo, hi) for _, _, _, lo, hi in dims])]
    return [centre, *corners]


def truth_model(cfg: Any, truth: Any, lkp: tuple[float, float]) -> DriftModel | None:
    """The truth's model where ``[truth.drift]`` overrides the belief's (None: no override)."""
    if truth is None:
        return None
    t = truth.drift
    kw: dict[str, Any] = {}
    for key in ("category", "current_sd_ms", "wind_ms", "wind_to_deg", "downwind_slope",
                "crosswind_slope", "leeway_sd_ms", "jibe_per_h"):  # fmt: skip
        v = getattr(t, key)
        if v is not None:
            kw[{"current_sd_ms": "current_sd"}.get(key, key)] = v
    if t.current_ms:
        kw["current"] = (float(t.current_ms[0]), float(t.current_ms[1]))
    if not kw:
        return None
    return dataclasses.replace(model(cfg, lkp), **kw)


def model(cfg: Any, lkp: tuple[float, float]) -> DriftModel:
    """The :class:`DriftModel` of a ``[drift]`` table, the last known position given in the
    area's frame."""
    cx, cy = cfg.current_ms
    return DriftModel(
        lkp=(float(lkp[0]), float(lkp[1])),
        lkp_sd_m=float(cfg.lkp_sd_m),
        t_lkp=float(cfg.lkp_time_s),
        current=(float(cx), float(cy)),
        current_sd=float(cfg.current_sd_ms),
        wind_ms=float(cfg.wind_ms),
        wind_to_deg=float(cfg.wind_to_deg),
        category=cfg.category,
        leeway_sd_ms=cfg.leeway_sd_ms,
        jibe_per_h=float(cfg.jibe_per_h),
        diffusivity=float(cfg.diffusivity_m2s),
        diffusion_dt_s=float(cfg.diffusion_dt_s),
        downwind_slope=cfg.downwind_slope,
        crosswind_slope=cfg.crosswind_slope,
    )


@dataclass(frozen=True)
class DriftSource:
    """Where a mission's sample paths come from: the model, or an ensemble file (its
    trajectories on the mission's clock, in the area's frame) and optionally an independent
    truth file (SPEC §12.1, §12.2)."""

    model: DriftModel | None
    table: TablePaths | None = None
    truth_table: TablePaths | None = None
    #: SPEC §12.4's bank (the box's centre, then its corners); the truth's own model when
    #: ``[truth.drift]`` says how it differs (SPEC §12.4's wrong-drift regimes)
    members: tuple[DriftModel, ...] = ()
    truth_model: DriftModel | None = None
    #: the key and path that named the file (for one-line errors)
    file_key: str = "drift.ensemble_file"
    file_path: str = ""

    @property
    def t_lkp(self) -> float:
        if self.model is not None and self.table is None:
            return self.model.t_lkp
        assert self.table is not None
        return float(self.table.times[0])

    def check_horizon(self, horizon_s: float) -> None:
        """Refuse (one line) an ensemble file whose clock ends before the mission's last
        scan."""
        from possearch.errors import ConfigError

        for table, key in ((self.table, self.file_key), (self.truth_table, "drift.truth_file")):
            if table is not None and float(table.times[-1]) < horizon_s - 1e-6:
                raise ConfigError(
                    key,
                    f"the file's trajectories end {float(table.times[-1]):g} s after the "
                    f"mission's start, before its last scan at {horizon_s:g} s",
                    self.file_path,
                    "an ensemble that covers the mission (or fewer search.max_steps)",
                )

    def truth(
        self, rng: np.random.Generator, count: int, horizon_s: float
    ) -> tuple[Ensemble, NDArray[np.int64]]:
        """``count`` true objects (SPEC §12.2) and the file trajectories they were taken from
        (to be removed from the belief's ensemble; empty when independent)."""
        none = np.zeros(0, dtype=np.int64)
        if self.truth_table is not None:
            idx = np.sort(rng.choice(self.truth_table.n, size=count, replace=False))
            return Ensemble.of(self.truth_table.take(idx)), none
        if self.table is not None:
            idx = np.sort(rng.choice(self.table.n, size=count, replace=False)).astype(np.int64)
            return Ensemble.of(self.table.take(idx)), idx
        m = self.truth_model if self.truth_model is not None else self.model
        assert m is not None
        return Ensemble.of(m.draw(rng, count, horizon_s)), none

    def bank_particles(self, rng: np.random.Generator, n: int, horizon_s: float) -> list[Paths]:
        """``n`` sample paths of each member of the bank (SPEC §12.4), in bank order."""
        members = self.members or ((self.model,) if self.model is not None else ())
        if not members:
            raise ValueError("a bank needs the drift model (not an ensemble file)")
        return [m.draw(rng, n, horizon_s) for m in members]

    def particles(
        self, rng: np.random.Generator, n: int, horizon_s: float, exclude: NDArray[np.int64]
    ) -> Paths:
        """The belief's sample paths: ``n`` draws of the model, or the file's trajectories
        but those of the truth (a subset of ``n`` drawn by ``rng`` when the file has more;
        a file is never drawn with repeats)."""
        if self.table is None:
            assert self.model is not None
            return self.model.draw(rng, n, horizon_s)
        keep = np.setdiff1d(np.arange(self.table.n, dtype=np.int64), exclude)
        if n < keep.size:
            keep = np.sort(rng.choice(keep, size=n, replace=False)).astype(np.int64)
        return self.table.take(keep)


def concat_paths(parts: list[Paths]) -> Paths:
    """One ensemble of several members' paths, in order (a bank as one ensemble)."""
    if len(parts) == 1:
        return parts[0]
    if not all(isinstance(p, LeewayPaths) for p in parts):
        raise ValueError("only the model's paths are joined into a bank")
    ps: list[LeewayPaths] = parts  # type: ignore[assignment]
    k = max(p.jibes.shape[1] for p in ps)
    jibes = np.concatenate([np.pad(p.jibes, ((0, 0), (0, k - p.jibes.shape[1])),
                                   constant_values=np.inf) for p in ps])  # fmt: skip
    return LeewayPaths(ps[0].t0, np.concatenate([p.x0 for p in ps]),
                       np.concatenate([p.v for p in ps]), np.concatenate([p.cw for p in ps]),
                       jibes, ps[0].walk_t, np.concatenate([p.walk for p in ps]))  # fmt: skip
