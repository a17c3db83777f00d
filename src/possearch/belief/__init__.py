"""Information states: the Bayesian threat map and the possibilistic maps."""

from possearch.belief.base import GridBelief
from possearch.belief.bayes import (
    BayesMap,
    bayes_posterior,
    binary_entropy,
    expected_entropy,
    report_probability,
)
from possearch.belief.possibilistic import (
    PossibilisticMap,
    interval_possibilities,
    possibilistic_posterior,
    possibilistic_uncertainty,
)

__all__ = [
    "BayesMap",
    "GridBelief",
    "PossibilisticMap",
    "bayes_posterior",
    "binary_entropy",
    "expected_entropy",
    "interval_possibilities",
    "possibilistic_posterior",
    "possibilistic_uncertainty",
    "report_probability",
]
