"""The documentation site: it builds offline with no warning, its configuration reference is
the schema's, and the tutorials' commands run (scaled down: two runs, a few steps)."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers import ROOT

TUTORIALS = sorted((ROOT / "docs" / "tutorials").glob("*.md"))


def test_the_configuration_reference_is_generated_from_the_schema(tmp_path):
    subprocess.run([sys.executable, str(ROOT / "docs" / "gen_config_reference.py"),
                    str(tmp_path)], check=True)  # fmt: skip
    for name in ("configuration.md", "presets.md"):
        committed = (ROOT / "docs" / "reference" / name).read_text(encoding="utf-8")
        got = (tmp_path / name).read_text(encoding="utf-8")
        assert got == committed, f"{name}: run python docs/gen_config_reference.py"
    committed = (ROOT / "docs" / "reference" / "configuration.md").read_text(encoding="utf-8")
    presets = (ROOT / "docs" / "reference" / "presets.md").read_text(encoding="utf-8")
    assert "## `drift-piw`" in presets and "| `drift.lkp_y_m` | 30000.0" in presets
    # every section of a scenario and a few keys a user looks for, with default and unit
    for key in ("area.cell_size_m", "sensor.false_alarm", "drift.wind_ms", "truth.drift.wind_ms",
                "planner.transit_below"):  # fmt: skip
        assert f"| `{key}` |" in committed, key
    assert "| `drift.wind_ms` | 0.0 | m/s |" in committed


def test_the_site_builds_offline_with_no_warning(tmp_path):
    mkdocs = Path(sys.executable).with_name("mkdocs")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    p = subprocess.run([str(mkdocs), "build", "--strict", "--site-dir", str(tmp_path / "site")],
                       cwd=ROOT, capture_output=True, text=True, env=env, timeout=600)  # fmt: skip
    assert p.returncode == 0, p.stderr[-3000:]
    assert "WARNING" not in p.stderr, p.stderr[-3000:]
    site = tmp_path / "site"
    pages = (
        "index.html",
        "getting-started.html",
        "tutorials/drift.html",
        "reference/configuration.html",
        "reference/api.html",
        "changelog.html",
    )
    for page in pages:
        assert (site / page).stat().st_size > 2000, page
    api = (site / "reference" / "api.html").read_text(encoding="utf-8")
    assert "GridBelief" in api and "ParticleBelief" in api  # the docstrings, rendered
    assert "0.4.0" in (site / "changelog.html").read_text(encoding="utf-8")


def tutorial_commands(page: Path) -> list[str]:
    """The ``possearch`` commands of a page's shell blocks, continuation lines joined."""
    text = page.read_text(encoding="utf-8")
    out = []
    for block in re.findall(r"```(?:sh|bash)\n(.*?)```", text, flags=re.S):
        joined = block.replace("\\\n", " ")
        for line in joined.splitlines():
            line = line.split("  #")[0].strip()
            if line.startswith("possearch "):
                out.append(line)
    return out


def scaled(cmd: str, work: Path) -> list[str]:
    """A tutorial command made small: two runs, twenty steps, no figures, its outputs under
    ``work`` (``--out docs/results/x`` too: a test never writes into the repository)."""
    args = shlex.split(cmd)[1:]
    sub = args[0]
    fixed: list[str] = []
    i = 0
    while i < len(args):
        a = args[i]
        if a == "--out":
            fixed += ["--out", str(work / args[i + 1].replace("/", "_"))]
            i += 2
            continue
        if a == "--runs":
            fixed += ["--runs", "2"]
            i += 2
            continue
        if a.startswith("out/"):  # an earlier command's output (view, report)
            a = str(work / a.replace("/", "_"))
        fixed.append(a)
        i += 1
    if sub in ("run", "experiment", "sweep", "plan"):
        fixed += ["--steps", "20"]
    if sub in ("run", "experiment", "sweep", "live"):
        fixed += ["--no-figures"]
    if sub in ("experiment", "sweep") and "--runs" not in fixed:
        fixed += ["--runs", "2"]
    return fixed


@pytest.mark.slow
@pytest.mark.parametrize("page", TUTORIALS, ids=lambda p: p.stem)
def test_every_tutorial_command_runs(page, tmp_path):
    commands = tutorial_commands(page)
    for cmd in commands:
        args = scaled(cmd, tmp_path)
        quiet = ["--quiet"] if args[0] not in ("view", "report") else []
        p = subprocess.run([sys.executable, "-m", "possearch", *args, *quiet], cwd=ROOT,
                           capture_output=True, text=True, timeout=600, input="")  # fmt: skip
        assert p.returncode == 0, f"{cmd}\n-> {args}\n{p.stderr[-2000:]}"


def test_the_tutorials_have_commands():
    # a page without one is a page the test above cannot keep from rotting
    counts = {p.stem: len(tutorial_commands(p)) for p in TUTORIALS}
    assert len(counts) >= 6 and all(n >= 1 for n in counts.values()), counts
