"""Methods are a belief model and a planner, written ``BELIEF`` or ``BELIEF:PLANNER``.

``greedy`` is the default planner, so every 0.1 name (``bayes-true``, ...) keeps its meaning
and, through its canonical name, its random streams (SPEC §10.2). Beliefs and planners are
registered by name; one call makes a new one selectable in configs and on the command
line, and nothing else in the core needs to change::

    from possearch.methods import register_belief, register_planner
    register_belief("bayes-optimist", lambda sc, name: ..., "Bayes with a generous curve")
    register_planner("straight", lambda sc, name: StraightPlanner(), "never turn")

Packages can also declare entry points in the groups ``possearch.beliefs`` and
``possearch.planners`` (``name = "module:factory"``); they are loaded on first lookup.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any

import numpy as np

from possearch.accounting import scan_spacings, sweep_width
from possearch.belief import BayesMap, GridBelief, PossibilisticMap
from possearch.belief.profile import ProfileMap, SharedMap
from possearch.config.scenario import Scenario
from possearch.errors import ConfigError, load_entry_point
from possearch.planning.base import Planner
from possearch.planning.greedy import GreedyPlanner
from possearch.planning.lawnmower import LawnmowerPlanner, half_range
from possearch.planning.lookahead import LookaheadPlanner
from possearch.planning.mcts import TreeSearchPlanner
from possearch.planning.patterns import ExpandingSquarePlanner, RegionLawnmowerPlanner
from possearch.world.build import curve, world
from possearch.world.sensor import Curve, GaussianCurve

BeliefFactory = Callable[[Scenario, str], GridBelief]
PlannerFactory = Callable[[Scenario, str], Planner]

DEFAULT_PLANNER = "greedy"

_BELIEFS: dict[str, tuple[BeliefFactory, str]] = {}
_PLANNERS: dict[str, tuple[PlannerFactory, str]] = {}
_ENTRY_POINTS_LOADED = False


def register_belief(name: str, factory: BeliefFactory, description: str = "") -> None:
    """Make belief model ``name`` selectable; ``factory(scenario, name)`` builds it."""
    _check_name(name, "belief")
    _BELIEFS[name] = (factory, description)


def register_planner(name: str, factory: PlannerFactory, description: str = "") -> None:
    """Make planner ``name`` selectable; ``factory(scenario, name)`` builds it."""
    _check_name(name, "planner")
    _PLANNERS[name] = (factory, description)


#: the 0.1 name of :func:`register_belief`
register_method = register_belief


def _check_name(name: str, what: str) -> None:
    if not name or ":" in name or "," in name or not name.isprintable() or name != name.strip():
        raise ValueError(f"{what} name {name!r}: must be non-empty, without ':' ',' or spaces")


def _load_entry_points() -> None:
    global _ENTRY_POINTS_LOADED
    if _ENTRY_POINTS_LOADED:
        return
    _ENTRY_POINTS_LOADED = True
    for group, table in (("possearch.beliefs", _BELIEFS), ("possearch.planners", _PLANNERS)):
        for ep in entry_points(group=group):
            if ep.name not in table:
                table[ep.name] = (load_entry_point(ep), f"from {ep.value}")


def belief_names() -> list[str]:
    _load_entry_points()
    return list(_BELIEFS)


def planner_names() -> list[str]:
    _load_entry_points()
    return list(_PLANNERS)


def belief_description(name: str) -> str:
    return _BELIEFS[name][1]


def planner_description(name: str) -> str:
    return _PLANNERS[name][1]


def method_names() -> list[str]:
    """The belief models (each is a method with the default planner)."""
    return belief_names()


@dataclass(frozen=True)
class Method:
    """A parsed method: belief model and planner names."""

    belief: str
    planner: str = DEFAULT_PLANNER

    @property
    def name(self) -> str:
        """Canonical name: ``BELIEF`` for the default planner, else ``BELIEF:PLANNER``."""
        return self.belief if self.planner == DEFAULT_PLANNER else f"{self.belief}:{self.planner}"

    def __str__(self) -> str:
        return self.name


def _unknown(key: str, what: str, name: str, options: list[str], full: str) -> ConfigError:
    close = difflib.get_close_matches(name, options, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return ConfigError(key, f"unknown {what}{hint}", full, "one of " + ", ".join(options))


def parse_method(text: str, key: str = "--method") -> Method:
    """``BELIEF`` or ``BELIEF:PLANNER`` -> :class:`Method`, both parts checked."""
    if not isinstance(text, str):
        raise ConfigError(key, "wrong type", text, "a method name BELIEF[:PLANNER]")
    belief, sep, planner = text.strip().partition(":")
    if sep and not planner:
        raise ConfigError(key, "empty planner after ':'", text, "BELIEF or BELIEF:PLANNER")
    planner = planner or DEFAULT_PLANNER
    beliefs, planners = belief_names(), planner_names()
    if belief not in beliefs:
        raise _unknown(key, "belief model", belief, beliefs, text)
    if planner not in planners:
        raise _unknown(key, "planner", planner, planners, text)
    return Method(belief, planner)


def canonical(text: str, key: str = "--method") -> str:
    """The canonical name of a method text (checked)."""
    return parse_method(text, key).name


def check_method(text: str, key: str = "--method") -> str:
    """Raise a one-line error unless ``text`` names a method; return its canonical name."""
    return canonical(text, key)


def parse_methods(text: str, key: str = "--methods") -> list[str]:
    """A comma-separated list of methods -> canonical names (distinct, non-empty)."""
    names = [m.strip() for m in text.split(",") if m.strip()]
    if not names:
        raise ConfigError(key, "empty", text, "one or more methods BELIEF[:PLANNER]")
    out = [canonical(m, key) for m in names]
    if len(set(out)) != len(out):
        raise ConfigError(key, "a method is listed twice", text, "distinct methods")
    return out


def check_tau_keys(scenario: Scenario) -> None:
    """Every ``search.tau_by_method`` / ``search.poss_reward_by_method`` key must name a
    method."""
    for table in ("tau_by_method", "poss_reward_by_method"):
        for name in sorted(getattr(scenario.search, table)):
            parse_method(name, f"search.{table}.{name}")


def _by_method(by: dict, method: str, default):
    m = parse_method(method)
    for name in (m.name, m.belief):
        if name in by:
            return by[name]
    return default


def tau_for(scenario: Scenario, method: str) -> float:
    """The estimate threshold of a method: its own, its belief's, or ``search.tau``."""
    return _by_method(scenario.search.tau_by_method, method, scenario.search.tau)


def reward_for(scenario: Scenario, method: str) -> str:
    """The possibilistic reward of a method: its own, its belief's, or ``search.poss_reward``."""
    s = scenario.search
    return _by_method(s.poss_reward_by_method, method, s.poss_reward)


def make_belief(scenario: Scenario, method: str | Method) -> GridBelief:
    """The information state of ``method`` for ``scenario``, in its initial state.

    A belief that models motion (``capabilities().moving``: the particle beliefs) needs a
    ``[drift]`` scenario, and a drift scenario needs such a belief (the maps assume targets
    that stand still, SPEC §12): either mismatch is one line."""
    m = method if isinstance(method, Method) else parse_method(method)
    b = _BELIEFS[m.belief][0](scenario, m.name)
    moving = b.capabilities().moving
    if scenario.drift is not None and not moving:
        raise ConfigError("--method", f"belief {m.belief!r} assumes targets that stand still; "
                          "the scenario's objects drift ([drift])", m.name,
                          "a belief of moving targets: bayes-drift, bayes-drift-mid, bayes-static, "
                          "bayes-drift-mixture, possibilistic-drift or robust-drift")  # fmt: skip
    if scenario.drift is None and moving:
        raise _needs_drift(m.belief)
    return b


def check_fits(scenario: Scenario, method: str | Method) -> None:
    """Refuse, in one line and before anything is written, a method that cannot fly the
    scenario (a map belief on a drift, a particle belief without one, the expanding square
    without a datum): its belief and planner are built, and thrown away (nothing is drawn).
    Only a :class:`ConfigError` is raised here; any other failure of a factory (a belief from
    outside that fails) is left to the runs, which report it as theirs."""
    try:
        make_belief(scenario, method)
        make_planner(scenario, method)
    except ConfigError:
        raise
    except Exception:  # noqa: BLE001 - reported by the runs that fly it, in one line each
        return


def make_planner(scenario: Scenario, method: str | Method) -> Planner:
    m = method if isinstance(method, Method) else parse_method(method)
    return _PLANNERS[m.planner][0](scenario, m.name)


# -- the built-in beliefs and planners -----------------------------------------------------------
def _possibilistic(sc: Scenario, name: str) -> GridBelief:
    return PossibilisticMap(world(sc).grid, world(sc).knowledge, tau_for(sc, name), sc.search.zeta,
                            world(sc).prior_interval, reward_for(sc, name))  # fmt: skip


def _family(family: str, curves: tuple | None) -> str:
    """``auto``: the parameters family when both band curves are eq. 18 (it did better
    whatever family the truth came from, docs/results/robust/family), else the mixture."""
    if family != "auto":
        return family
    return "parameters" if curves is not None else "mixture"


def _profile(shared: bool) -> BeliefFactory:
    def factory(sc: Scenario, name: str) -> GridBelief:
        s = sc.sensor
        a, b = curve(s.pd_a), curve(s.pd_b)
        curves = (a, b) if isinstance(a, GaussianCurve) and isinstance(b, GaussianCurve) else None
        cls = SharedMap if shared else ProfileMap
        return cls(
            world(sc).grid,
            world(sc).knowledge,
            tau_for(sc, name),
            sc.search.zeta,
            world(sc).prior_interval,
            _family(sc.search.profile_family, curves),
            sc.search.profile_points,
            sc.search.profile_fa_points,
            curves,
            reward_for(sc, name),
        )

    return factory


def _bayes(which: str) -> BeliefFactory:
    def factory(sc: Scenario, name: str) -> GridBelief:
        w = world(sc)
        band = w.band
        curves: dict[str, Curve] = {
            "true": w.true_curve,
            "mid": band.mid,
            "lo": band.lo,
            "hi": band.hi,
        }
        return BayesMap(
            world(sc).grid,
            world(sc).knowledge,
            curves[which],
            tau_for(sc, name),
            sc.search.zeta,
            sc.search.bayes_reward,
            world(sc).prior_interval,
        )

    return factory


register_belief("possibilistic", _possibilistic, "possibility maps on the Pd band (the paper)")
register_belief(
    "possibilistic-profile",
    _profile(False),
    "one fixed unknown curve in the band, profiled per cell (SPEC §10.8)",
)
register_belief(
    "possibilistic-shared",
    _profile(True),
    "one unknown curve in the band for the whole map, learnt (SPEC §10.8)",
)
register_belief("bayes-true", _bayes("true"), "Bayes with the true Pd curve (matched)")
register_belief("bayes-mid", _bayes("mid"), "Bayes with the mid-point of the band (mismatched)")
register_belief("bayes-lo", _bayes("lo"), "Bayes with the lower edge of the band")
register_belief("bayes-hi", _bayes("hi"), "Bayes with the upper edge of the band")


def _needs_drift(name: str) -> ConfigError:
    return ConfigError("drift", f"belief {name!r} needs a drifting object", None,
                       "a [drift] table (SPEC §12.1), e.g. --preset drift-piw")  # fmt: skip


def _precise_fa(w: Any) -> Any:
    """The world's sensor knowledge, refused in one line unless 0 < F < 1 (a particle
    belief's likelihood ratios divide by F and by 1 - F)."""
    k = w.knowledge
    if not 0.0 < k.false_alarm < 1.0:
        raise ConfigError("sensor.false_alarm", "a particle belief needs 0 < F < 1",
                          k.false_alarm, "a false-alarm probability inside (0, 1)")  # fmt: skip
    return k


def _particles(which: str, frozen: bool) -> BeliefFactory:
    def factory(sc: Scenario, name: str) -> GridBelief:
        from possearch.belief.particles import ParticleBelief  # drift missions only

        w = world(sc)
        dr = sc.drift
        if dr is None or w.drift is None:
            raise _needs_drift(name)
        k = _precise_fa(w)
        curve_of: dict[str, Curve] = {"true": w.true_curve, "mid": w.band.mid}
        return ParticleBelief(w.grid, k, curve_of[which], tau_for(sc, name), w.drift,
                              dr.particles, sc.targets.count, dr.resample_below, dr.reward,
                              frozen, sc.planner.transit_below)  # fmt: skip

    return factory


def _mixture(sc: Scenario, name: str) -> GridBelief:
    b = _particles("true", False)(sc, name)
    b.mixture = True  # type: ignore[attr-defined]
    return b


def _bank_of(sc: Scenario, name: str):
    """The world and the ``[drift]`` table of a belief on the box's bank (SPEC §12.4): a
    drift of the model, not of a file (one line otherwise)."""
    w = world(sc)
    dr = sc.drift
    if dr is None or w.drift is None:
        raise _needs_drift(name)
    if w.drift.model is None or w.drift.table is not None:
        raise ConfigError(
            "drift.ensemble_file",
            f"belief {name!r} draws its bank from the model's box",
            dr.ensemble_file,
            "no ensemble file (SPEC §12.4)",
        )
    return w, dr


def _possible_drift(sc: Scenario, name: str) -> GridBelief:
    from possearch.belief.possible_drift import PossibilisticDrift  # drift missions only

    w, dr = _bank_of(sc, name)
    k = w.knowledge
    if not 0.0 < k.fa_lo:
        raise ConfigError("sensor.false_alarm", f"belief {name!r} needs F_lo > 0", k.fa_lo,
                          "a false-alarm interval inside (0, 1)")  # fmt: skip
    return PossibilisticDrift(w.grid, k, w.band, tau_for(sc, name), sc.search.zeta, w.drift,
                              dr.particles, sc.targets.count, dr.poss_reward,
                              sc.planner.transit_below)  # fmt: skip


def _robust_drift(sc: Scenario, name: str) -> GridBelief:
    from possearch.belief.possible_drift import RobustDrift  # drift missions only

    w, dr = _bank_of(sc, name)
    k = _precise_fa(w)
    return RobustDrift(w.grid, k, w.true_curve, tau_for(sc, name), w.drift, dr.particles,
                       sc.targets.count, sc.planner.transit_below)  # fmt: skip


register_belief(
    "robust-drift",
    _robust_drift,
    "Gamma-maximin on the drift box's bank: the worst member's detections (§12.4)",
)
register_belief(
    "bayes-drift-mixture",
    _mixture,
    "bayes-drift on the drift box's bank, its members weighted equally (SPEC §12.4)",
)
register_belief(
    "possibilistic-drift",
    _possible_drift,
    "possibilities per particle of the drift box's bank, the Pd band (SPEC §12.4)",
)
register_belief("bayes-drift", _particles("true", False),
                "particles of the drift model, Bayes with the true Pd (SPEC §12.3)")  # fmt: skip
register_belief("bayes-drift-mid", _particles("mid", False),
                "particles of the drift model, Bayes with the band's mid-point Pd")  # fmt: skip
register_belief(
    "bayes-static",
    _particles("true", True),
    "particles held at the last known position: drift ignored (SPEC §12.3)",
)
register_planner("greedy", lambda sc, name: GreedyPlanner(), "one step ahead (the paper)")


def _lawnmower(sc: Scenario, name: str) -> Planner:
    pl, d = sc.planner, sc.drone
    speed = d.speed_mps
    spacing = pl.lane_spacing_m
    if spacing is None:
        spacing = 2.0 * half_range(world(sc).band.lo, sc.sensor.max_range_m)
        if spacing <= 0.0:
            raise ConfigError(
                "planner.lane_spacing_m",
                "the lower band curve is below 0.5 at every range; give the spacing",
                None,
                "a spacing in metres",
            )
    heading = None if pl.lane_heading_deg is None else math.radians(pl.lane_heading_deg)
    radius = min(world(sc).actions.orbit_radii(speed))
    w = world(sc)
    air = w.airspace
    zones = None if air is None else air.zones_wkb
    if w.drift is not None:  # over the ensemble's 90 % region at mid-mission (SPEC §12.5)
        mid = 0.5 * sc.search.max_steps * float(np.max(w.actions.duration))
        return RegionLawnmowerPlanner(w.grid, speed, radius, spacing, heading, zones, mid)
    return LawnmowerPlanner(w.grid, speed, radius, spacing, heading, zones)


register_planner("lawnmower", _lawnmower, "boustrophedon lanes, as search crews fly (SPEC §10.6)")


def _expanding_square(sc: Scenario, name: str) -> Planner:
    w = world(sc)
    if w.drift is None:
        raise ConfigError(
            "--method",
            "the expanding square is centred on a drift's datum",
            name,
            "a [drift] scenario (SPEC §12.5), e.g. --preset drift-piw",
        )
    spacing = sc.planner.lane_spacing_m
    if spacing is None:
        s = min(scan_spacings(w))
        r, alt = w.truth.max_range_m, w.truth.altitude_m
        spacing = sweep_width(w.band.lo, s, r, alt)
    radius = min(w.actions.orbit_radii(sc.drone.speed_mps))
    return ExpandingSquarePlanner(spacing, radius)


register_planner(
    "expanding-square",
    _expanding_square,
    "IAMSAR's expanding square on the drift's datum, spacing = sweep width (SPEC §12.5)",
)


def _lookahead(depth: int) -> PlannerFactory:
    def factory(sc: Scenario, name: str) -> Planner:
        return LookaheadPlanner(depth, sc.planner.discount)

    return factory


for _n in range(1, 6):
    register_planner(
        f"lookahead-{_n}",
        _lookahead(_n),
        f"every sequence of {_n} actions scored exactly, branch and bound (SPEC §10.7)",
    )


def _mcts(sc: Scenario, name: str) -> Planner:
    pl = sc.planner
    return TreeSearchPlanner(pl.depth, pl.iterations, pl.exploration, pl.discount)


register_planner(
    "mcts", _mcts, "UCT tree search, planner.depth / iterations / exploration (SPEC §10.7)"
)
