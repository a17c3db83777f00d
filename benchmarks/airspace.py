"""Issue 22's check of airspace and endurance, at its full size: 100 jittered missions per
planner on the paper preset with a 20 km x 10 km no-fly zone in the middle, an endurance that
ends the search early and ``reachable`` admissibility.

    python benchmarks/airspace.py [--runs 100] [--workers 2]

For greedy, lookahead-2, mcts (default budget) and the lawnmower, every mission's flyable
polyline is tested against the zone with GEOS (shapely), and its end against the home: every
drone back within one turn radius with flight time <= endurance - reserve. Prints one line
per planner (violations, missions, mean steps, mean time home, wall time) and exits 1 on any
violation. tests/test_endurance.py flies 3 of these missions per planner.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "src"))

METHODS = ("bayes-true", "bayes-true:lookahead-2", "bayes-true:mcts", "bayes-true:lawnmower")
ENDURANCE, RESERVE = 9000.0, 300.0


def scenario(zone_file: str):
    from possearch.config.presets import preset_dict
    from possearch.config.scenario import from_dict

    d = preset_dict("paper")
    d["area"]["no_fly_file"] = zone_file
    d["drone"].update(endurance_s=ENDURANCE, reserve_s=RESERVE, start_jitter_m=5000.0,
                      start_jitter_deg=30.0)  # fmt: skip
    d["planner"] = {"admissibility": "reachable"}
    return from_dict(d)


def one(args: tuple[str, str, int]) -> tuple[str, int, bool, bool, bool, int, float]:
    import shapely

    from possearch.mission.batch import fly
    from possearch.outputs.flightplan import drone_paths
    from possearch.world.build import world
    from possearch.world.endurance import turn_radius

    zone_file, method, run = args
    sc = scenario(zone_file)
    zone = shapely.box(40_000, 40_000, 60_000, 50_000)
    res = fly(sc, method, seed=0, run=run)
    (path,) = drone_paths(res, sc)
    clear = not shapely.LineString(path.xy).intersects(zone)
    r = turn_radius(world(sc).actions, sc.drone.speed_mps)
    end = (float(res.columns["x_m"][-1]), float(res.columns["y_m"][-1]))
    home = math.dist(end, res.starts[0, :2]) <= r
    t = res.time_home_s[0]
    in_time = t is not None and t <= ENDURANCE - RESERVE
    from possearch.world.endurance import HOME

    flown = int(np.count_nonzero(res.phase != HOME))  # steps before it was home
    return method, run, clear, home, in_time, flown, float(t or math.nan)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=100)
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args()
    bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        m = np.zeros((90, 100), dtype=bool)
        m[40:50, 40:60] = True
        zone_file = str(Path(tmp) / "zone.npy")
        np.save(zone_file, m)
        scenario(zone_file)  # validate once here
        with ProcessPoolExecutor(a.workers) as pool:
            for method in METHODS:
                t0 = time.perf_counter()
                rows = list(pool.map(one, [(zone_file, method, i) for i in range(a.runs)]))
                wall = time.perf_counter() - t0
                v = sum(not (c and h and t) for _, _, c, h, t, _, _ in rows)
                bad += v
                steps = np.mean([r[5] for r in rows])
                home = np.nanmean([r[6] for r in rows]) / 3600
                crossed = sum(not r[2] for r in rows)
                print(f"{method:24s} violations {v} of {len(rows)} (zone crossed {crossed}); "
                      f"mean {steps:.1f} steps, home after {home:.2f} h; {wall:.0f} s",
                      flush=True)  # fmt: skip
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
