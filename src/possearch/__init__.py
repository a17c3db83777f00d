"""possearch: autonomous area search for targets with a partly known sensor.

Implements the possibilistic search of Chen, Ristic & Kim, "A Possibilistic Formulation
of Autonomous Search for Targets" (Entropy 26(6):520, 2024) and its Bayesian baselines.

The public names below (``__version__`` too) are loaded on first use (PEP 562), so that
``import possearch`` imports nothing and the command line starts fast, with an early Ctrl-C
handled by the CLI (``python -m possearch`` from its first line), not by an import in
progress.
"""

from __future__ import annotations

from possearch._lazy import lazy_getattr

_EXPORTS = {
    "__version__": "possearch.version",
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

__all__ = sorted(_EXPORTS)


__getattr__ = lazy_getattr("possearch", _EXPORTS, globals())


def __dir__() -> list[str]:
    return sorted(__all__)
