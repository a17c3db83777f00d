"""The README's Python example runs as written."""

import matplotlib

from tests.helpers import ROOT


def test_readme_python_example_runs(tmp_path, monkeypatch):
    matplotlib.use("Agg")
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    code = text.split("## Python\n\n```python\n")[1].split("```")[0]
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {})
    assert (tmp_path / "mission.png").stat().st_size > 10_000


def test_the_readmes_name_the_commit_each_result_was_made_at():
    """Every commit a README paragraph names beside a link to a ``docs/results`` directory
    is the commit (a prefix of it) that one of that directory's ``report.md`` files says
    made it, or a commit the paragraph marks as 0.2's."""
    import re

    made: dict[str, set[str]] = {}
    for report in (ROOT / "docs" / "results").rglob("report.md"):
        top = report.relative_to(ROOT / "docs" / "results").parts[0]
        for c in re.findall(r"\(commit ([0-9a-f]{7,40})\)", report.read_text(encoding="utf-8")):
            made.setdefault(top, set()).add(c)
    assert made
    readmes = [ROOT / "README.md", *(ROOT / "docs" / "results").rglob("README.md")]
    checked = 0
    for readme in readmes:
        for para in readme.read_text(encoding="utf-8").split("\n\n"):
            dirs = set(re.findall(r"docs/results/([\w-]+)/", para))
            if readme.parent != ROOT:
                dirs.add(readme.relative_to(ROOT / "docs" / "results").parts[0])
            earlier = set(re.findall(r"0\.2's, made at commit ([0-9a-f]{7,40})", para))
            for commit in set(re.findall(r"at commit ([0-9a-f]{7,40})", para)) - earlier:
                for d in dirs & set(made):
                    checked += 1
                    assert any(c.startswith(commit) for c in made[d]), (readme.name, d, commit)
    assert checked >= 1
