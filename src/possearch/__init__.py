"""possearch: autonomous area search for targets with a partly known sensor.

Implements the possibilistic search of Chen, Ristic & Kim, "A Possibilistic Formulation
of Autonomous Search for Targets" (Entropy 26(6):520, 2024) and its Bayesian baselines.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("possearch")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

from possearch.errors import ConfigError, ExperimentError, PossearchError  # noqa: E402
from possearch.methods import make_belief, method_names, register_method  # noqa: E402
from possearch.mission import MissionResult, place_targets, run_mission, start_pose  # noqa: E402
from possearch.presets import load_preset, preset_names  # noqa: E402
from possearch.scenario import Scenario, from_dict, load_toml, loads_toml  # noqa: E402

__all__ = [
    "ConfigError",
    "ExperimentError",
    "MissionResult",
    "PossearchError",
    "Scenario",
    "__version__",
    "from_dict",
    "load_preset",
    "load_toml",
    "loads_toml",
    "make_belief",
    "method_names",
    "place_targets",
    "preset_names",
    "register_method",
    "run_mission",
    "start_pose",
]
