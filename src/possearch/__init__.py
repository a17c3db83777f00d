"""possearch: autonomous area search for targets with a partly known sensor.

Implements the possibilistic search of Chen, Ristic & Kim, "A Possibilistic Formulation
of Autonomous Search for Targets" (Entropy 26(6):520, 2024) and its Bayesian baselines.
"""

from possearch.config.presets import preset_names
from possearch.config.scenario import (
    Scenario,
    from_dict,
    load_config,
    load_preset,
    load_toml,
    loads_toml,
)
from possearch.errors import ConfigError, ExperimentError, PossearchError
from possearch.methods import (
    make_belief,
    make_planner,
    method_names,
    parse_method,
    register_belief,
    register_method,
    register_planner,
)
from possearch.mission import fly, place_targets, run_mission, start_pose, start_poses
from possearch.records import MissionResult
from possearch.version import __version__

__all__ = [
    "ConfigError",
    "ExperimentError",
    "MissionResult",
    "PossearchError",
    "Scenario",
    "__version__",
    "fly",
    "from_dict",
    "load_config",
    "load_preset",
    "load_toml",
    "loads_toml",
    "make_belief",
    "make_planner",
    "method_names",
    "parse_method",
    "place_targets",
    "preset_names",
    "register_belief",
    "register_method",
    "register_planner",
    "run_mission",
    "start_pose",
    "start_poses",
]
