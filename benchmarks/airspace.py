"""Issues 22 and 34's check of airspace and endurance, at full size, under the default
settings (``planner.admissibility = "auto"``: reachable with zones): 100 jittered missions per
planner on the paper preset with a 20 km x 10 km no-fly zone, in the middle (``middle``,
y 40-50 km) or straight ahead of the start (``ahead``, y 30-40 km: 0.3 flew 20 km inside it
under the defaults), and an endurance that ends the search early.

    python benchmarks/airspace.py [--runs 100] [--workers 2] [--case middle ahead]

For greedy, lookahead-2, mcts (default budget) and the lawnmower, every mission's flyable
polyline (the chords written) and its flown arc (each action's coordinated turn sampled 100
times) are tested against the zone with GEOS (shapely), and its end against the home: every
drone back within one turn radius with flight time <= endurance - reserve. Prints one line
per planner and case (violations, missions, blocked, mean steps, mean time home, wall time)
and exits 1 on any violation. tests/test_endurance.py and tests/test_safety.py fly small
versions of these missions.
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


ZONES = {"middle": (40_000, 40_000, 60_000, 50_000), "ahead": (40_000, 30_000, 60_000, 40_000)}


def scenario(zone_file: str):
    from possearch.config.presets import preset_dict
    from possearch.config.scenario import from_dict

    d = preset_dict("paper")
    d["area"]["no_fly_file"] = zone_file
    d["drone"].update(endurance_s=ENDURANCE, reserve_s=RESERVE, start_jitter_m=5000.0,
                      start_jitter_deg=30.0)  # fmt: skip
    return from_dict(d)  # the default planner settings


def arc(res, sc) -> np.ndarray:
    """The flown arc: each action's coordinated turn sampled 100 times."""
    from possearch.world.motion import coordinated_turn

    c = res.columns
    x, y, th = res.starts[0]
    pts = [(x, y)]
    for om, du in zip(c["turn_rate_rad_s"].tolist(), c["duration_s"].tolist(), strict=True):
        if du > 0.0:
            t = np.linspace(0.0, du, 101)[1:]
            xs, ys, ths = coordinated_turn(x, y, th, sc.drone.speed_mps, om, t)
            pts += list(zip(xs.tolist(), ys.tolist(), strict=True))
            x, y, th = float(xs[-1]), float(ys[-1]), float(ths[-1])
    return np.asarray(pts)


def one(args: tuple[str, str, int, str]) -> tuple[str, int, bool, bool, bool, int, float, bool]:
    import shapely

    from possearch.mission.batch import fly
    from possearch.outputs.flightplan import drone_paths
    from possearch.world.build import world
    from possearch.world.endurance import turn_radius

    zone_file, method, run, case = args
    sc = scenario(zone_file)
    zone = shapely.box(*ZONES[case])
    res = fly(sc, method, seed=0, run=run)
    (path,) = drone_paths(res, sc)
    clear = not shapely.LineString(path.xy).intersects(zone)
    clear &= not shapely.LineString(arc(res, sc)).intersects(zone)
    r = turn_radius(world(sc).actions, sc.drone.speed_mps)
    end = (float(res.columns["x_m"][-1]), float(res.columns["y_m"][-1]))
    home = math.dist(end, res.starts[0, :2]) <= r
    t = res.time_home_s[0]
    in_time = t is not None and t <= ENDURANCE - RESERVE
    from possearch.world.endurance import BLOCKED, HOME

    flown = int(np.count_nonzero(res.phase < HOME))  # steps before it was home
    blocked = bool(np.any(res.phase == BLOCKED))
    return method, run, clear, home, in_time, flown, float(t or math.nan), blocked


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=100)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--case", nargs="+", choices=sorted(ZONES), default=["middle", "ahead"])
    a = p.parse_args()
    bad = 0
    with tempfile.TemporaryDirectory() as tmp, ProcessPoolExecutor(a.workers) as pool:
        for case in a.case:
            x0, y0, x1, y1 = (v // 1000 for v in ZONES[case])
            m = np.zeros((90, 100), dtype=bool)
            m[y0:y1, x0:x1] = True
            zone_file = str(Path(tmp) / f"{case}.npy")
            np.save(zone_file, m)
            scenario(zone_file)  # validate once here
            for method in METHODS:
                t0 = time.perf_counter()
                jobs = [(zone_file, method, i, case) for i in range(a.runs)]
                rows = list(pool.map(one, jobs))
                wall = time.perf_counter() - t0
                v = sum(not (c and h and t) for _, _, c, h, t, _, _, _ in rows)
                bad += v
                steps = np.mean([r[5] for r in rows])
                home = np.nanmean([r[6] for r in rows]) / 3600
                crossed = sum(not r[2] for r in rows)
                held = sum(r[7] for r in rows)
                print(f"{case:6s} {method:24s} violations {v} of {len(rows)} (zone crossed "
                      f"{crossed}, blocked {held}); mean {steps:.1f} steps, home after "
                      f"{home:.2f} h; {wall:.0f} s", flush=True)  # fmt: skip
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
