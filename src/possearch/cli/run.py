"""``possearch run``: fly one mission and write its files."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from possearch.cli._common import _check_out, _painter, check_waypoints, load_scenario
from possearch.cli._options import _add_scenario, _seed, _steps
from possearch.cli._signals import raise_pending


def add_parser_run(sub: Any) -> None:
    """The arguments of ``possearch run``."""
    r = sub.add_parser(
        "run",
        help="fly one search mission and write its files",
        description="Fly one mission; write steps.csv, targets.csv, "
        "summary.json and figures into --out.",
    )
    _add_scenario(r)
    r.add_argument(
        "--method",
        default="possibilistic",
        help="search method BELIEF[:PLANNER] (see 'possearch methods'; default: %(default)s)",
    )
    r.add_argument(
        "--seed",
        type=_seed,
        default=0,
        help="random seed, >= 0 (run 0 of the "
        "experiment streams of this seed; default: %(default)s)",
    )
    r.add_argument(
        "--steps",
        type=_steps,
        default=None,
        help="decision steps (default: search.max_steps of the scenario)",
    )
    r.add_argument(
        "--out",
        type=Path,
        required=True,
        help="output directory (created; must be empty unless --force)",
    )
    r.add_argument("--animate", action="store_true", help="also write mission.gif")
    r.add_argument(
        "--stop",
        action="store_true",
        help="apply the stopping rule "
        "(search.stop_epsilon, information units per step) instead of running "
        "all steps",
    )
    r.add_argument("--force", action="store_true", help="write into a non-empty --out")
    r.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    r.add_argument("--quiet", action="store_true", help="print nothing on success")


def cmd_run(a: argparse.Namespace) -> int:
    from possearch.files import own_directory
    from possearch.methods import check_fits, parse_method

    sc = load_scenario(a.preset, a.config, a.sets)
    method = parse_method(a.method).name
    check_fits(sc, method)
    if a.steps is not None:
        check_waypoints(sc, a.steps, "--steps")
    _check_out(a.out, a.force)
    # forked now, with the library loaded: matplotlib loads in it while the mission flies,
    # and the three figures are drawn side by side at the end (drawing pd.png early kept
    # the painter busy when the mission ended: 0.92 -> 0.89 s a warm run)
    painter = _painter(not a.no_figures)
    try:
        with own_directory(a.out):
            return _run_into(a, sc, method, painter)
    finally:
        if painter is not None:
            painter.close()


def _run_into(a: argparse.Namespace, sc, method: str, painter) -> int:
    from possearch.methods import tau_for
    from possearch.mission import fly
    from possearch.mission.warm import warm_first_run
    from possearch.outputs import MissionRecorder, write_mission

    warm_first_run(sc, method)  # an empty numba cache: compile on both cores
    steps = a.steps if a.steps is not None else sc.search.max_steps
    recorder = MissionRecorder(sc, steps, a.animate, raise_pending)
    t0 = time.perf_counter()
    res = fly(sc, method, a.seed, 0, a.steps, stop_epsilon=None if a.stop else 0.0,
              on_step=recorder)  # fmt: skip
    wall = time.perf_counter() - t0
    written, notes = write_mission(a.out, res, sc, a.seed, recorder, not a.no_figures,
                                   painter=painter)  # fmt: skip
    for note in notes:
        print(f"warning: {note}", file=sys.stderr)
    if not a.quiet:
        f = res.final()
        tau = tau_for(sc, method)
        fleet = f" with {res.n_drones} drones" if res.n_drones > 1 else ""
        print(
            f"{method} on {sc.name}{fleet}, seed {a.seed}: {res.n_steps} steps in {wall:.2f} s; "
            f"OSPA {f['ospa_m'] / 1e3:.2f} km, {f['true_positives']} true / "
            f"{f['false_positives']} false positives, {f['targets_detected']} of "
            f"{res.targets.shape[0]} targets detected (tau {tau:g}, "
            f"zeta {sc.search.zeta:g}, {sc.sensor.detection_model} model)"
        )
        print(f"wrote {', '.join(written)} to {a.out}")
    return 0
