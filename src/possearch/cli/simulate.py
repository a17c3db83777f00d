"""``possearch simulate``: the truth played against a live mission over the protocol."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from possearch.cli._common import _check_out, load_scenario
from possearch.cli._options import _add_scenario, _seed, _steps
from possearch.cli._signals import raise_pending
from possearch.cli.live import _host_port, _token


def add_parser_simulate(sub: Any) -> None:
    """The arguments of ``possearch simulate``."""
    sm = sub.add_parser(
        "simulate",
        help="play the truth against a live mission over the protocol",
        description="Start 'possearch live' as a child process over pipes (or connect to one "
        "with --connect) and drive it with the simulator: targets, truth and the sensing "
        "streams of run 0 of --seed (SPEC §7.1). With metre coordinates the live mission's "
        "decisions and steps.csv equal 'possearch run' with the same seed.",
    )
    _add_scenario(sm)
    sm.add_argument(
        "--method",
        default="possibilistic",
        help="search method BELIEF[:PLANNER] (default: %(default)s)",
    )
    sm.add_argument("--seed", type=_seed, default=0, help="the run's streams (default %(default)s)")
    sm.add_argument(
        "--steps",
        type=_steps,
        default=None,
        help="stop after this many decision steps (default: search.max_steps)",
    )
    g = sm.add_mutually_exclusive_group(required=True)
    g.add_argument(
        "--out",
        type=Path,
        default=None,
        help="the live mission's directory (a child 'possearch live' is started)",
    )
    g.add_argument(
        "--connect",
        default=None,
        metavar="HOST:PORT",
        help="drive a 'possearch live --listen' already running",
    )
    sm.add_argument(
        "--token-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="the shared secret of --connect",
    )
    sm.add_argument("--no-figures", action="store_true", help="the child writes no figures")
    sm.add_argument("--quiet", action="store_true", help="print nothing on success")


def cmd_simulate(a: argparse.Namespace) -> int:
    from possearch.live.simulate import connect, simulate, spawn
    from possearch.methods import check_fits, parse_method

    sc = load_scenario(a.preset, a.config, a.sets)
    method = parse_method(a.method).name
    check_fits(sc, method)
    if a.connect:
        link = connect(*_host_port("--connect", a.connect), _token(a.token_file))
    else:
        _check_out(a.out, False)
        args = ["--method", method, "--seed", str(a.seed), "--out", str(a.out), "--quiet"]
        if a.no_figures:
            args.append("--no-figures")
        link = spawn(sc, args)
    with link:
        summary = simulate(
            sc, method, a.seed, link, a.steps, check=raise_pending, end=bool(a.connect)
        )
    if not a.quiet:
        ospa = summary["ospa_m"]  # None: the live mission was told no truth (a drift)
        score = "no truth told" if ospa is None else f"OSPA {ospa / 1e3:.2f} km"
        print(
            f"{method} on {sc.name}, seed {a.seed}: {summary['steps']} steps over the protocol "
            f"({summary['messages']} messages); {score}"
        )
    return 0
