"""The README's and the documentation pages' examples run as written; the commits they
name beside a results directory are the commits that made it."""

import matplotlib

from tests.helpers import ROOT


def test_readme_python_example_runs(tmp_path, monkeypatch):
    matplotlib.use("Agg")
    import re

    # every Python block of the page, in order, in one namespace (the second uses the first's)
    text = (ROOT / "docs" / "getting-started.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 2
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for i, code in enumerate(blocks):
        exec(compile(code, f"getting-started.md block {i + 1}", "exec"), namespace)
    assert (tmp_path / "mission.png").stat().st_size > 10_000
    assert (tmp_path / "run7" / "steps.csv").is_file()
    assert namespace["m"].done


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
    readmes = [ROOT / "README.md", *(ROOT / "docs").rglob("*.md")]
    readmes = [r for r in readmes if r.name != "report.md"]
    checked = 0
    for readme in readmes:
        for para in readme.read_text(encoding="utf-8").split("\n\n"):
            dirs = set(re.findall(r"(?:docs/|\.\./|^|[(\[`])results/([\w-]+)/", para))
            if (ROOT / "docs" / "results") in readme.parents:
                dirs.add(readme.relative_to(ROOT / "docs" / "results").parts[0])
            earlier = set(re.findall(r"0\.2's, made at commit ([0-9a-f]{7,40})", para))
            for commit in set(re.findall(r"at commit ([0-9a-f]{7,40})", para)) - earlier:
                for d in dirs & set(made):
                    checked += 1
                    assert any(c.startswith(commit) for c in made[d]), (readme.name, d, commit)
    assert checked >= 1


def _section(page: str) -> str:
    return (ROOT / "docs" / page).read_text(encoding="utf-8")


def test_readme_live_walk_through_answers_as_shown(tmp_path):
    """The three JSON lines of the live walk-through, piped into the command it shows, give
    the replies it shows (their shown fields)."""
    import json
    import re
    import subprocess
    import sys

    sec = _section("tutorials/live.md")
    command = sec.split("```sh\n")[1].split("```")[0].split()
    lines = sec.split("```jsonl\n")[1].split("```")[0]
    shown = sec.split("```text\n")[1].split("```")[0].splitlines()
    assert command[:2] == ["possearch", "live"] and len(lines.splitlines()) == 3
    out = tmp_path / "live"
    args = [a if a != "out/live" else str(out) for a in command[1:]]
    p = subprocess.run(
        [sys.executable, "-m", "possearch", *args, "--no-figures"],
        input=lines, capture_output=True, text=True, timeout=300, cwd=ROOT,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    replies = [json.loads(x) for x in p.stdout.splitlines()]
    assert len(replies) == len(shown) == 3
    for reply, text in zip(replies, shown, strict=True):
        # every "key":number or "key":"string" pair the README shows, to its digits
        for key, value in re.findall(r'"(\w+)":("[^"]*"|-?[\d.]+)', text):
            got = reply if key in reply else {**reply.get("end", {}),
                                              **(reply.get("estimates") or [{}])[0]}  # fmt: skip
            assert key in got, key
            if value.startswith('"'):
                assert got[key] == value.strip('"'), key
            else:
                assert str(got[key]).startswith(value.rstrip(".")), (key, got[key], value)


def test_readme_rl_example_runs():
    sec = _section("tutorials/live.md")
    code = sec.split("```python\n")[1].split("```")[0]
    assert len(code.strip().splitlines()) == 5
    exec(compile(code, "live.md", "exec"), {})
