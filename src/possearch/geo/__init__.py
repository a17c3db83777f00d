"""Geographic areas, raster priors and GIS exports (SPEC §10.9): the ``possearch[geo]`` extra.

The core never imports this package: a rectangle in metres needs none of it. A config that
names a polygon, a raster or a longitude/latitude start calls :func:`require`, which fails
in one line naming the extra when pyproj, shapely or rasterio is missing.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from possearch.errors import ConfigError

EXTRA = "pip install 'possearch[geo]'"


def require(key: str, module: str) -> ModuleType:
    """Import ``module`` for config key ``key``, or a one-line error naming the extra."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ConfigError(
            key, f"needs {module.split('.')[0]}, which is not installed", None, EXTRA
        ) from None
