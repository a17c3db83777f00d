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
