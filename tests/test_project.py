"""The project's own promises (issue 33): one version number, the specification it cites."""

from __future__ import annotations

import re
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest

from possearch.version import __version__

ROOT = Path(__file__).resolve().parents[1]


def test_one_version_everywhere():
    """The installed metadata (pyproject.toml reads version.py), the command line and the
    CHANGELOG's newest section say the same version."""
    assert version("possearch") == __version__
    out = subprocess.run([sys.executable, "-m", "possearch", "--version"], capture_output=True,
                         text=True, check=True).stdout  # fmt: skip
    assert out.strip() == f"possearch {__version__}"
    newest = re.search(r"^## (\S+)", (ROOT / "CHANGELOG.md").read_text(), re.M)
    assert newest is not None and newest.group(1) == __version__
    project = (ROOT / "pyproject.toml").read_text().split("[project]\n")[1].split("\n[")[0]
    assert "\nversion = " not in project  # no second copy in pyproject.toml


def test_docs_spec_is_the_shared_specification():
    """docs/SPEC.md is the specification the code cites: the shared one, where it is beside
    the checkout (CI lays it there)."""
    shared = ROOT.parent / "shared" / "SPEC.md"
    if not shared.exists():
        pytest.skip("../shared/SPEC.md is not beside this checkout")
    assert (ROOT / "docs" / "SPEC.md").read_bytes() == shared.read_bytes()


def test_every_section_the_code_cites_exists():
    """Each "SPEC §N.M" cited in the source names a section of docs/SPEC.md."""
    spec = (ROOT / "docs" / "SPEC.md").read_text()
    sections = set(re.findall(r"^#{2,3} (\d+(?:\.\d+)?)[ .]", spec, re.M))
    cited = set()
    for path in (ROOT / "src").rglob("*.py"):
        cited |= set(re.findall(r"SPEC §(\d+(?:\.\d+)?)", path.read_text()))
    assert cited, "no citation found: the pattern is wrong"
    assert cited <= sections, sorted(cited - sections)
