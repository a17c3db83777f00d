"""An experiment's mean final maps on a geographic area, as GeoTIFF (SPEC §10.9); ``data`` is
a :class:`possearch.report.tables.ExperimentData`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from possearch.records import presence_layers, unpack_layers
from possearch.world.build import world


def write_mean_maps(data: Any, out: Path, point: int = 0) -> list[str]:
    """Geographic areas: ``maps_<method>.tif``, each layer's mean over the paired runs'
    final maps (SPEC §10.9); nothing for a rectangle."""
    sc = data.scenario
    geo = world(sc).geo
    if geo is None or not data.runs:
        return []
    from possearch.geo.export import write_maps_tif
    from possearch.methods import make_belief

    g = world(sc).grid
    written = []
    for m in data.methods:
        blobs = data.store.final_maps(point, m, data.runs)
        if len(blobs) != len(data.runs):
            continue  # runs stored before the maps were kept
        stack = np.stack([unpack_layers(b, g.n_cells) for b in blobs]).astype(np.float64)
        mean = list(stack.mean(axis=0))
        names = presence_layers(make_belief(sc, m).maps())
        name = f"maps_{m.replace(':', '_')}.tif"
        write_maps_tif(out / name, geo, dict(zip(names, mean, strict=True)), g.active)
        written.append(name)
    return written
