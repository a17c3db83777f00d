"""The scenario configuration, in one import (the 0.2 module; its parts now live apart).

Schema (:mod:`possearch.config.schema`), validation (:mod:`possearch.config.validate`) and
loading (:mod:`possearch.config.load`) are separate modules; the world a scenario describes
(grid, truth, starts, priors) is built by :mod:`possearch.world.build`. This module keeps
the names users import.
"""

from __future__ import annotations

from possearch.config.load import (
    from_dict,
    load_config,
    load_preset,
    load_toml,
    loads_toml,
    replace,
)
from possearch.config.schema import (
    AreaConfig,
    CurveConfig,
    DroneConfig,
    FleetConfig,
    OspaConfig,
    PlanConfig,
    PlannerConfig,
    PriorConfig,
    Scenario,
    SearchConfig,
    SensorConfig,
    TargetsConfig,
    rule,
)
from possearch.config.validate import validate
from possearch.world.build import MAX_CELLS

__all__ = [
    "MAX_CELLS",
    "AreaConfig",
    "CurveConfig",
    "DroneConfig",
    "FleetConfig",
    "OspaConfig",
    "PlanConfig",
    "PlannerConfig",
    "PriorConfig",
    "Scenario",
    "SearchConfig",
    "SensorConfig",
    "TargetsConfig",
    "from_dict",
    "load_config",
    "load_preset",
    "load_toml",
    "loads_toml",
    "replace",
    "rule",
    "validate",
]
