"""possearch: autonomous area search for targets with a partly known sensor.

Implements the possibilistic search of Chen, Ristic & Kim, "A Possibilistic Formulation
of Autonomous Search for Targets" (Entropy 26(6):520, 2024) and its Bayesian baselines.

The public names below are loaded on first use (PEP 562), so that ``import possearch``
and the command line start fast and an early Ctrl-C is handled by the CLI, not by an
import in progress.
"""

from __future__ import annotations

import importlib
from typing import Any

from possearch.version import __version__

_EXPORTS = {
    "ConfigError": "possearch.errors",
    "ExperimentError": "possearch.errors",
    "PossearchError": "possearch.errors",
    "MissionResult": "possearch.records",
    "Scenario": "possearch.config.scenario",
    "from_dict": "possearch.config.scenario",
    "load_config": "possearch.config.scenario",
    "load_preset": "possearch.config.scenario",
    "load_toml": "possearch.config.scenario",
    "loads_toml": "possearch.config.scenario",
    "preset_names": "possearch.config.presets",
    "make_belief": "possearch.methods",
    "make_planner": "possearch.methods",
    "method_names": "possearch.methods",
    "parse_method": "possearch.methods",
    "register_belief": "possearch.methods",
    "register_method": "possearch.methods",
    "register_planner": "possearch.methods",
    "fly": "possearch.mission",
    "place_targets": "possearch.mission",
    "run_mission": "possearch.mission",
    "start_pose": "possearch.mission",
    "start_poses": "possearch.mission",
}

__all__ = ["__version__", *sorted(_EXPORTS)]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'possearch' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
