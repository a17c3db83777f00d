"""The cost of search-theory accounting (SPEC §11.2, issue 21).

    python benchmarks/accounting.py [--repeats 5]

1. Per scan, the compiled :class:`~possearch.accounting.Accountant` on areas of 100, 400 and
   1 600 km x 90 km (1 km cells, the paper's 10 km range): the cost must not grow with the
   grid, only with the sensing area (second table: ranges 5, 10, 20 km on the paper's area).
2. Per mission, the paper preset's three methods flown with the accountant and with its
   ``scan`` replaced by a no-op, alternating in one process (the machines are shared and
   noisy: read the ratio).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import possearch.accounting as accounting
from possearch.accounting import Accountant
from possearch.config.load import from_dict
from possearch.config.presets import preset_dict
from possearch.methods import make_belief
from possearch.mission.batch import fly
from possearch.world.build import world
from possearch.world.sensor import Simulator


def per_scan(width_km: float, range_km: float, method: str = "bayes-mid", n: int = 400) -> float:
    """Mean microseconds per scan over ``n`` scans at random interior poses."""
    d = preset_dict("paper")
    d["area"]["width_m"] = width_km * 1e3
    d["sensor"]["max_range_m"] = range_km * 1e3
    sc = from_dict(d)
    w = world(sc)
    acc = Accountant.for_world(w, make_belief(sc, method).assumed_curve)
    sim = Simulator(w.grid, w.truth)
    rng = np.random.default_rng(0)
    poses = rng.uniform([0.0, 0.0], [w.grid.width_m, w.grid.height_m], size=(n, 2))
    areas = [sim.sensing_area(float(x), float(y)) for x, y in poses]
    acc.scan(*areas[0], *poses[0])  # compile or load
    t0 = time.perf_counter()
    for (cells, ranges), (x, y) in zip(areas, poses, strict=True):
        acc.scan(cells, ranges, float(x), float(y))
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    print("| area (km) | range (km) | us per scan (bayes-mid: 4 curves) |")
    print("|---|---|---|")
    for width, rng_km in ((100, 10), (400, 10), (1600, 10), (100, 5), (100, 20)):
        best = min(per_scan(width, rng_km) for _ in range(3))
        print(f"| {width} x 90 | {rng_km} | {best:.1f} |")
    sc = from_dict(preset_dict("paper"))
    original = Accountant.scan
    print()
    print("| method | mission with accounting (s) | without (s) | ratio |")
    print("|---|---|---|---|")
    for method in ("possibilistic", "bayes-true", "bayes-mid"):
        fly(sc, method, 0, run=0, steps=3)  # compile or load
        on: list[float] = []
        off: list[float] = []
        for r in range(a.repeats):
            for keep in (True, False):
                accounting.Accountant.scan = original if keep else (lambda self, *args: None)  # type: ignore[method-assign]
                t0 = time.perf_counter()
                fly(sc, method, 0, run=r + 1)
                (on if keep else off).append(time.perf_counter() - t0)
        accounting.Accountant.scan = original  # type: ignore[method-assign]
        m_on, m_off = statistics.median(on), statistics.median(off)
        print(f"| {method} | {m_on:.3f} | {m_off:.3f} | {m_on / m_off:.2f} |")


if __name__ == "__main__":
    main()
