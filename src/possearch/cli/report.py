"""``possearch report``, ``repair`` and ``compare``: what an experiment's database gives again."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def add_parser_report(sub: Any) -> None:
    """The arguments of ``possearch report``."""
    rep = sub.add_parser(
        "report", help="re-create tables, figures and report.md of an experiment from its database"
    )
    rep.add_argument("dir", type=Path, help="experiment directory holding runs.sqlite")
    rep.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    rep.add_argument(
        "--time-axis",
        action="store_true",
        help="Fig. 3 against the fleet's elapsed time instead of the step",
    )


def add_parser_repair(sub: Any) -> None:
    """The arguments of ``possearch repair``."""
    rp = sub.add_parser(
        "repair",
        help="keep the whole runs of a damaged experiment database (then --resume)",
        description="Rebuild DIR/runs.sqlite from its whole runs; the damaged file is kept "
        "as runs.sqlite.damaged. 'possearch experiment ... --resume' then recomputes the rest.",
    )
    rp.add_argument("dir", type=Path, help="experiment directory holding runs.sqlite")


def add_parser_compare(sub: Any) -> None:
    """The arguments of ``possearch compare``."""
    cmp_ = sub.add_parser(
        "compare",
        help="several experiments' mean OSPA against elapsed time (fleets of any size)",
        description="Write compare.csv, compare.md and compare_ospa_time.png into --out.",
    )
    cmp_.add_argument("dirs", type=Path, nargs="+", help="experiment directories")
    cmp_.add_argument(
        "--labels", default=None, help="comma-separated names (default: directory names)"
    )
    cmp_.add_argument("--out", type=Path, required=True, help="output directory")
    cmp_.add_argument("--no-figures", action="store_true", help="skip the PNG figure")
    cmp_.add_argument(
        "--force", action="store_true", help="overwrite files possearch did not write"
    )


def cmd_report(a: argparse.Namespace) -> int:
    from possearch.report.sweep import write_sweep_outputs
    from possearch.report.tables import open_store, write_outputs

    store, meta = open_store(a.dir)  # checked here, once
    store.close()
    if meta["kind"] == "sweep":
        written = write_sweep_outputs(a.dir, figures=not a.no_figures, checked=True)
    else:
        written = write_outputs(a.dir, figures=not a.no_figures, time_axis=a.time_axis,
                                checked=True)  # fmt: skip
    print(f"wrote {', '.join(written)} to {a.dir}")
    return 0


def cmd_repair(a: argparse.Namespace) -> int:
    from possearch.experiment.store import DB_NAME, Store, repair
    from possearch.files import own_directory

    with own_directory(a.dir):
        kept, dropped, kept_as = repair(a.dir / DB_NAME)
        kind = Store.open_readonly(a.dir / DB_NAME)
        try:
            command = "sweep" if kind.meta().get("kind") == "sweep" else "experiment"
        finally:
            kind.close()
    print(
        f"{a.dir}: kept {kept} whole runs, dropped {dropped}; the damaged file is "
        f"{kept_as}; continue with possearch {command} ... --out {a.dir} --resume"
    )
    return 0


def cmd_compare(a: argparse.Namespace) -> int:
    from possearch.report.compare import compare

    labels = a.labels.split(",") if a.labels else [d.name for d in a.dirs]
    written = compare(list(a.dirs), labels, a.out, figures=not a.no_figures, force=a.force)
    print(f"wrote {', '.join(written)} to {a.out}")
    return 0
