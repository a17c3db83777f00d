"""Make the OpenDrift Leeway ensembles committed beside this script (issue 35).

OpenDrift is GPL; possearch reads its files and never imports it. Run this in a side
environment, offline (``reader_constant``; ``land_binary_mask: 0`` skips the global land
mask, which would be downloaded otherwise)::

    python -m venv /tmp/odenv && /tmp/odenv/bin/pip install opendrift==1.14.13
    /tmp/odenv/bin/python tests/data/drift/make_leeway_fixture.py tests/data/drift

The case is ``drift-piw`` on the Earth (the preset ``drift-piw-file``): a person in the
water (object type 1, PIW-1) last seen at 3.60 E, 56.27 N (30 km north of the drone's start
of the rectangle placed at 3.0 E, 56.0 N) 3 h before the search starts, wind 8 m/s from the
west, current (0.25, 0.10) m/s with OpenDrift's own current uncertainty of 0.08 m/s.
``seed=`` reseeds NumPy's global stream in OpenDrift, so the truth ensemble, which must be
independent of the belief's, is a second run with another seed.
"""

from __future__ import annotations

import sys
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np
from opendrift.models.leeway import Leeway
from opendrift.readers import reader_constant

LKP_LON, LKP_LAT = 3.8055, 56.2697  # 30 km north of (50 km, 0 km) of the placed rectangle
START = datetime(2026, 1, 15, 6, 0, 0)  # the LKP's time: the mission starts 3 h later
HOURS = 10  # 3 h of drift before the search, 7 h of search (200 steps of at most 120 s)


def run(path: Path, number: int, seed: int, own: bool = False) -> None:
    o = Leeway(loglevel=50, seed=seed)
    o.add_reader(
        reader_constant.Reader(
            {
                "x_wind": 8.0,
                "y_wind": 0.0,  # 8 m/s from the west
                "x_sea_water_velocity": 0.25,
                "y_sea_water_velocity": 0.10,
                "land_binary_mask": 0,
            }
        )
    )
    o.set_config("drift:current_uncertainty", 0.08)
    o.seed_elements(
        lon=LKP_LON, lat=LKP_LAT, radius=3000.0, number=number, time=START, object_type=1
    )
    o.run(duration=timedelta(hours=HOURS), time_step=300, time_step_output=1800, outfile=str(path))
    if not own:
        return
    # OpenDrift's own numbers, from memory rather than the file, for the read-back test
    r = o.result
    np.savez_compressed(
        path.with_suffix(".npz"),
        lon=r.lon.values,
        lat=r.lat.values,
        time=(r.time.values - np.datetime64("1970-01-01")) / np.timedelta64(1, "s"),
    )


if __name__ == "__main__":
    out = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
    run(out / "leeway_piw.nc", 2000, seed=35)
    run(out / "leeway_piw_truth.nc", 200, seed=3535, own=True)
