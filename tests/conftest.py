"""Shared fixtures: a small scenario (the paper's, scaled by 0.4 in range) and helpers."""

from __future__ import annotations

import os

import pytest
from hypothesis import HealthCheck, settings

from possearch.config.presets import preset_dict
from possearch.config.scenario import from_dict
from possearch.testing import small_dict as testing_small_dict

settings.register_profile(
    "ci",
    max_examples=int(os.environ.get("POSSEARCH_HYPOTHESIS_EXAMPLES", "60")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
)
settings.load_profile("ci")


def small_dict() -> dict:
    """20 km x 18 km, 1 km cells, 8 targets in 5 km corners, curves of the paper x 0.4 (the
    conformance suites' scenario too: :func:`possearch.testing.small_dict`)."""
    return testing_small_dict()


@pytest.fixture
def small():
    return from_dict(small_dict())


@pytest.fixture
def paper():
    return from_dict(preset_dict("paper"))
