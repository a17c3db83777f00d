"""Search methods by name: which information state, with which sensor knowledge.

A method is a factory ``(scenario, method_name) -> GridBelief``. Register a new one with
:func:`register_method`; nothing else in the core needs to change.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from possearch.belief import BayesMap, GridBelief, PossibilisticMap
from possearch.errors import ConfigError
from possearch.sensor import Curve

if TYPE_CHECKING:
    from possearch.scenario import Scenario

Factory = Callable[["Scenario", str], GridBelief]

_METHODS: dict[str, tuple[Factory, str]] = {}


def register_method(name: str, factory: Factory, description: str = "") -> None:
    """Make ``name`` selectable in configs and on the command line."""
    _METHODS[name] = (factory, description)


def method_names() -> list[str]:
    return list(_METHODS)


def method_description(name: str) -> str:
    return _METHODS[name][1]


def check_method(name: str, key: str = "--method") -> str:
    if name not in _METHODS:
        import difflib

        close = difflib.get_close_matches(name, _METHODS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(key, "unknown method" + hint, name, "one of " + ", ".join(_METHODS))
    return name


def make_belief(scenario: Scenario, name: str, engine: str = "auto") -> GridBelief:
    """The information state of method ``name`` for ``scenario``, in its initial state.

    ``engine``: ``"auto"`` (compiled kernels where the curves allow), ``"numba"`` or
    ``"numpy"`` (the reference path); both give the same results up to rounding.
    """
    check_method(name)
    belief = _METHODS[name][0](scenario, name)
    return belief.use_engine(engine, scenario.sensor.max_range_m)


def _possibilistic(sc: Scenario, name: str) -> GridBelief:
    band = sc.sensor.band
    lo, hi = sc.sensor.fa_interval
    return PossibilisticMap(
        sc.grid.n_cells,
        band,
        lo,
        hi,
        sc.sensor.detection_model,
        sc.search.tau_for(name),
        sc.search.zeta,
    )


def _bayes(which: str) -> Factory:
    def factory(sc: Scenario, name: str) -> GridBelief:
        band = sc.sensor.band
        curves: dict[str, Curve] = {
            "true": sc.sensor.pd_true.curve(),
            "mid": band.mid,
            "lo": band.lo,
            "hi": band.hi,
        }
        return BayesMap(
            sc.grid.n_cells,
            curves[which],
            0.5 * sum(sc.sensor.fa_interval),  # F itself when precise (the paper)
            sc.sensor.detection_model,
            sc.search.tau_for(name),
            sc.search.zeta,
            sc.search.bayes_reward,
        )

    return factory


register_method("possibilistic", _possibilistic, "possibility maps on the Pd band (the paper)")
register_method("bayes-true", _bayes("true"), "Bayes with the true Pd curve (matched)")
register_method("bayes-mid", _bayes("mid"), "Bayes with the mid-point of the band (mismatched)")
register_method("bayes-lo", _bayes("lo"), "Bayes with the lower edge of the band")
register_method("bayes-hi", _bayes("hi"), "Bayes with the upper edge of the band")
