"""The argument types and the option groups several commands share."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import NoReturn

#: the most runs per method of one experiment (each is a row of every table and a task)
MAX_RUNS = 100_000


#: the most local worker processes (each forks the parent's memory)
MAX_WORKERS = 1024


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"error: {self.prog}: {message} (see --help)\n")


def _seconds(name: str, lo: float, hi: float):
    def conv(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: not a number (got {text!r})") from None
        if not lo <= v <= hi:  # NaN too
            raise argparse.ArgumentTypeError(
                f"{name}: out of range (got {text}; expected {lo:g} to {hi:g} s)"
            )
        return v

    return conv


def _positive_int(name: str):
    def conv(text: str) -> int:
        try:
            v = int(text)
        except (ValueError, OverflowError):
            raise argparse.ArgumentTypeError(
                f"{name}: not a whole number (got {text!r}; expected an integer >= 1)"
            ) from None
        if v < 1:
            raise argparse.ArgumentTypeError(f"{name}: out of range (got {v}; expected >= 1)")
        return v

    return conv


def _bounded_int(name: str, most: int):
    """A whole number from 1 to ``most``, checked before any work."""

    def conv(text: str) -> int:
        v = _positive_int(name)(text)
        if v > most:
            raise argparse.ArgumentTypeError(
                f"{name}: out of range (got {v}; expected 1 <= {name.lstrip('-')} <= {most})"
            )
        return v

    return conv


def _runs(text: str) -> int:
    return _bounded_int("--runs", MAX_RUNS)(text)


def _steps(text: str) -> int:
    from possearch.config.schema import MAX_STEPS

    return _bounded_int("--steps", MAX_STEPS)(text)


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--seed: not a whole number (got {text!r}; expected an integer >= 0)"
        ) from None
    if not 0 <= v < 2**63:
        raise argparse.ArgumentTypeError(
            f"--seed: out of range (got {v}; expected 0 <= seed < 2**63)"
        )
    return v


def _add_scenario(p: argparse.ArgumentParser, sweep: bool = False) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--preset",
        default=None,
        help="named scenario or, for sweep, a built-in sweep (see 'possearch presets'); "
        "default: paper"
        if sweep
        else "named scenario (see 'possearch presets'); default: paper",
    )
    g.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="scenario TOML file (a full config, or 'preset = \"NAME\"' plus "
        "overrides); lengths in metres, angles in degrees as the key names say",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        dest="sets",
        help=(
            "an axis of the sweep, KEY=V1,V2,... (TOML values; one value: a fixed override), "
            "e.g. --set sensor.false_alarm=0.001,0.005 (repeatable: the Cartesian product)"
            if sweep
            else "override one config key after the preset or file, e.g. "
            "--set sensor.false_alarm=0.001 (VALUE is TOML; repeatable)"
        ),
    )


def _add_execution(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--workers",
        type=_bounded_int("--workers", MAX_WORKERS),
        default=os.cpu_count() or 1,
        help="local worker processes (default: all cores, %(default)s here)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDR",
        help="run on Dask: tcp://HOST:PORT of a scheduler, or local:N for a local "
        "cluster of N workers (needs possearch[cluster])",
    )
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the work in --out: finished runs are kept",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument(
        "--quiet", action="store_true", help="no progress bar, only the one-line summary at the end"
    )
