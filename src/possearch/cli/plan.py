"""``possearch plan``: the flight plan a method flies when nothing is reported."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from possearch.cli._common import _check_out, check_waypoints, load_scenario
from possearch.cli._options import _add_scenario, _seed, _steps
from possearch.cli._signals import raise_pending


def add_parser_plan(sub: Any) -> None:
    """The arguments of ``possearch plan``."""
    pl = sub.add_parser(
        "plan",
        help="write the flight plan a method flies when nothing is reported",
        description="Fly the method's mission with no target and no false alarm and write "
        "its path as flight plans in WGS84 (SPEC §11.3): mission.plan (QGroundControl), "
        "mission.waypoints (QGC WPL 110), mission.kml, mission.gpx; one set per drone. "
        "A rectangle needs area.origin_lon / area.origin_lat.",
    )
    _add_scenario(pl)
    pl.add_argument(
        "--method", default="possibilistic",
        help="search method BELIEF[:PLANNER] (default: %(default)s)",
    )  # fmt: skip
    pl.add_argument(
        "--seed", type=_seed, default=0, help="the planner's stream (mcts); default %(default)s"
    )
    pl.add_argument(
        "--steps", type=_steps, default=None,
        help="decision steps (default: search.max_steps of the scenario)",
    )  # fmt: skip
    pl.add_argument(
        "--out", type=Path, required=True,
        help="output directory (created; must be empty unless --force)",
    )  # fmt: skip
    pl.add_argument("--force", action="store_true", help="write into a non-empty --out")
    pl.add_argument("--quiet", action="store_true", help="print nothing on success")


def cmd_plan(a: argparse.Namespace) -> int:
    from possearch.files import own_directory
    from possearch.methods import check_fits, parse_method
    from possearch.outputs.flightplan import require_placement

    sc = load_scenario(a.preset, a.config, a.sets)
    method = parse_method(a.method).name
    check_fits(sc, method)
    require_placement(sc)  # before any flying
    if a.steps is not None:
        check_waypoints(sc, a.steps, "--steps")
    _check_out(a.out, a.force)
    with own_directory(a.out):
        return _plan_into(a, sc, method)


def _plan_into(a: argparse.Namespace, sc, method: str) -> int:
    from possearch.mission.batch import fly_open_loop
    from possearch.outputs.flightplan import drone_paths, flight_plans, write_flight_plans

    res = fly_open_loop(sc, method, a.seed, a.steps, on_step=lambda *_: raise_pending())
    plans = flight_plans(res, sc)
    written = write_flight_plans(a.out, plans)
    if not a.quiet:
        for i, (path, p) in enumerate(zip(drone_paths(res, sc), plans, strict=True)):
            print(
                f"drone {i}: {len(path) - 1} waypoints ({int(path.scan.sum())} scan poses), "
                f"{path.length_m / 1e3:.1f} km, {path.time_s[-1] / 60:.1f} min at "
                f"{p.altitude_m:g} m above home"
            )
        print(f"{method} on {sc.name}: wrote {', '.join(written)} to {a.out}")
    return 0
