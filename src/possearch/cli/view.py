"""``possearch view``: the run in the browser, offline."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def add_parser_view(sub: Any) -> None:
    """The arguments of ``possearch view``."""
    v = sub.add_parser(
        "view",
        help="write DIR/mission.html: the run in the browser, offline (maps at every step)",
        description="Write one self-contained HTML page of a 'possearch run' directory: the "
        "area and its mask, the map layers at any step (slider, player), the trajectories "
        "and the estimates against the true targets. It requests nothing from any host.",
    )
    v.add_argument("dir", type=Path, help="directory written by 'possearch run'")
    v.add_argument(
        "--out", type=Path, default=None, help="page to write (default DIR/mission.html)"
    )
    v.add_argument("--force", action="store_true", help="overwrite a file possearch did not write")


def cmd_view(a: argparse.Namespace) -> int:
    from possearch.report.viewer import write_view

    for path in write_view(a.dir, a.out, force=a.force):
        print(f"wrote {path}")
    return 0
