"""Shared fixtures: a small scenario (the paper's, scaled by 0.4 in range) and helpers."""

from __future__ import annotations

import copy
import os

import pytest
from hypothesis import HealthCheck, settings

from possearch.config.presets import preset_dict
from possearch.config.scenario import from_dict

settings.register_profile(
    "ci",
    max_examples=int(os.environ.get("POSSEARCH_HYPOTHESIS_EXAMPLES", "60")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
)
settings.load_profile("ci")


def small_dict() -> dict:
    """20 km x 18 km, 1 km cells, 8 targets in 5 km corners, curves of the paper x 0.4."""
    d = copy.deepcopy(preset_dict("paper"))
    d["name"] = "small"
    d["area"].update(width_m=20_000.0, height_m=18_000.0)
    d["targets"].update(count=8, corner_m=5_000.0)
    d["sensor"].update(max_range_m=4_000.0)
    d["sensor"]["pd_true"] = {"kind": "gaussian", "mu_m": 1_400.0, "sigma_m": 368.0}
    d["sensor"]["pd_a"] = {"kind": "gaussian", "mu_m": 1_200.0, "sigma_m": 320.0}
    d["sensor"]["pd_b"] = {"kind": "gaussian", "mu_m": 3_200.0, "sigma_m": 800.0}
    d["drone"].update(start_x_m=10_000.0, start_y_m=0.0, speed_mps=20.0)
    d["search"].update(max_steps=40)
    return d


@pytest.fixture
def small():
    return from_dict(small_dict())


@pytest.fixture
def paper():
    return from_dict(preset_dict("paper"))
