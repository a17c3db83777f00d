"""``possearch presets``, ``methods`` and ``config``: what there is."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from possearch.cli._common import load_scenario
from possearch.cli._options import _add_scenario


def add_parser_info(sub: Any) -> None:
    """The arguments of ``possearch presets / methods / config``."""
    sub.add_parser("presets", help="list the preset scenarios")
    sub.add_parser("methods", help="list the belief models and planners")
    c = sub.add_parser("config", help="print a scenario as TOML that --config accepts")
    _add_scenario(c)


def cmd_presets(a: argparse.Namespace) -> int:
    from possearch.config.presets import PRESETS, SWEEPS

    print("scenarios (run, experiment, sweep --preset NAME):")
    for name, d in PRESETS.items():
        print(f"  {name:<14} {d['description']}")
    print("sweeps (sweep --preset NAME):")
    for name, d in SWEEPS.items():
        print(f"  {name:<14} {d['description']}")
    return 0


def cmd_methods(a: argparse.Namespace) -> int:
    from possearch.methods import (
        DEFAULT_PLANNER,
        belief_description,
        belief_names,
        planner_description,
        planner_names,
    )

    width = max(len(n) for n in [*belief_names(), *planner_names()]) + 1
    print("belief models (a method is BELIEF or BELIEF:PLANNER):")
    for name in belief_names():
        print(f"  {name:<{width}} {belief_description(name)}")
    print(f"planners (default {DEFAULT_PLANNER}):")
    for name in planner_names():
        print(f"  {name:<{width}} {planner_description(name)}")
    return 0


def cmd_config(a: argparse.Namespace) -> int:
    sc = load_scenario(a.preset, a.config, a.sets)
    sys.stdout.write(sc.to_toml())
    return 0
