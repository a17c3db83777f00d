"""possearch.testing's conformance suites on every built-in belief, planner and mission
writer, and on a package from outside (a belief, a planner and a writer, each in its own
file, registered by entry points) installed into a temporary directory."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from possearch import methods
from possearch.outputs.registry import writers
from possearch.testing import check_belief, check_planner, check_writer

methods._load_entry_points()
import possearch.outputs.mission  # noqa: E402,F401 - registers the mission writers

# (a test module's NAME-oracle wrappers are registered at its import, and are not beliefs
# of their own: their copies share the wrapped methods)
BELIEFS = sorted(n for n in methods.belief_names()
                 if not n.startswith("_") and not n.endswith("-oracle"))  # fmt: skip
# the deeper look-aheads are the same code as lookahead-3 with a longer horizon (minutes)
PLANNERS = sorted(n for n in methods.planner_names()
                  if not n.startswith("_") and n not in ("lookahead-4", "lookahead-5"))  # fmt: skip


@pytest.mark.parametrize("name", BELIEFS)
def test_every_builtin_belief_passes_the_suite(name):
    passed = set(check_belief(methods._BELIEFS[name][0]))
    want = {"public face", "maps in range", "rewards", "copy is independent", "update",
            "deterministic", "sequence reward", "predict", "flies with greedy",
            "flies with lookahead-2", "flies with mcts", "flies with lawnmower"}  # fmt: skip
    assert want <= passed, want - passed
    # Bayes' exact reward with its table bounds its rewards and scores only contenders
    assert ("contending" in passed) == (name in ("bayes-true", "bayes-mid", "bayes-lo",
                                                 "bayes-hi")), passed  # fmt: skip


@pytest.mark.parametrize("name", PLANNERS)
def test_every_builtin_planner_passes_the_suite(name):
    assert check_planner(methods._PLANNERS[name][0])


import possearch.report.sweep  # noqa: E402,F401 - registers the sweep's writers
import possearch.report.tables  # noqa: E402,F401 - the experiment's
import possearch.report.viewer  # noqa: E402,F401 - the viewer's page

WRITERS = [(k, w.name) for k in ("mission", "experiment", "sweep", "viewer") for w in writers(k)]


def test_every_file_possearch_writes_is_a_registered_writer():
    # the files of each kind, as the commands list them, each from a writer of its own
    names = {k: [n for kk, n in WRITERS if kk == k] for k in ("mission", "experiment", "sweep")}
    assert {"steps", "summary", "history", "figures"} <= set(names["mission"])
    assert names["experiment"][:7] == ["mean_ospa", "diff_ospa", "mean_pos", "diff_pos",
                                       "steps", "report", "maps"]  # fmt: skip
    assert names["experiment"][-1] == "figures" and "drift" in names["experiment"]
    assert names["sweep"] == ["sweep_csv", "regret_csv", "report", "figures"]
    assert ("viewer", "page") in WRITERS


@pytest.mark.parametrize(("kind", "name"), WRITERS, ids=[f"{k}-{n}" for k, n in WRITERS])
def test_every_builtin_writer_passes_the_suite(kind, name):
    (w,) = [w for w in writers(kind) if w.name == name]
    assert check_writer(kind, w.write) == ["writes the files it names", "deterministic"]


def test_the_suites_catch_a_broken_belief_and_planner():
    # a suite that cannot fail is no suite: a belief whose copy shares its maps, a planner
    # that flies out of the area and one that returns no Plan are each refused by name
    from possearch.belief import BayesMap
    from possearch.planning.base import Plan
    from possearch.world.build import world

    class Shared(BayesMap):
        def copy(self):
            return self  # not a copy: its updates change the original

    def shared(sc, name):
        w = world(sc)
        return Shared(w.grid, w.knowledge, w.band.hi, prior=w.prior_interval)

    with pytest.raises(AssertionError, match="copy"):
        check_belief(shared)

    class Hasty(BayesMap):
        def contending_rewards(self, ex, ey, admissible, tie_tolerance):
            out = self.rewards_at(ex, ey, admissible)
            out[np.argmax(out)] = -np.inf  # drops the best action
            return out

    def hasty(sc, name):
        w = world(sc)
        return Hasty(w.grid, w.knowledge, w.band.hi, prior=w.prior_interval)

    with pytest.raises(AssertionError, match="contending"):
        check_belief(hasty)

    class Outward:
        def plan(self, view, rng):
            import numpy as np

            ex, _, _ = view.actions.end_poses(view.x, view.y, view.theta, view.speed)
            return Plan(int(np.argmax(ex)), 1)  # the farthest east, out of S at the edge

    with pytest.raises(AssertionError, match="admissible"):
        check_planner(lambda sc, name: Outward())

    class Lazy:
        def plan(self, view, rng):
            return 3

    with pytest.raises(AssertionError, match="plan"):
        check_planner(lambda sc, name: Lazy())

    def careless(ctx):
        (ctx.out / "a.txt").write_text("a")
        (ctx.out / "b.txt").write_text("b")
        return ["a.txt"]  # wrote two, named one

    with pytest.raises(AssertionError, match="files"):
        check_writer("mission", careless)


def outside_files() -> dict[str, str]:
    """The outside package's files, as docs/extending.md shows them (code blocks titled with
    the file's path): the guide is the package the test installs."""
    import re

    from tests.helpers import ROOT

    text = (ROOT / "docs" / "extending.md").read_text(encoding="utf-8")
    files = dict(re.findall(r'```\w+ title="([^"]+)"\n(.*?)```', text, flags=re.S))
    files["outside/__init__.py"] = ""
    return files


@pytest.mark.slow
def test_an_outside_package_installs_passes_the_suites_and_flies(tmp_path):
    src = tmp_path / "pkg"
    files = outside_files()
    assert {"pyproject.toml", "outside/belief.py", "outside/planner.py", "outside/writer.py",
            "outside/kernels.py", "outside/compiled.py", "outside/motion.py",
            "outside/drifting.py"} <= set(files)  # fmt: skip
    for rel, text in files.items():
        p = src / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
    site = tmp_path / "site"
    pip = [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index",
           "--no-build-isolation", "--target", str(site), str(src)]  # fmt: skip
    r = subprocess.run(pip, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    env = {"PYTHONPATH": str(site)}
    check = textwrap.dedent("""
        from possearch import methods
        from possearch.outputs.registry import writers
        from possearch.testing import check_belief, check_planner, check_writer
        import possearch.outputs.mission
        methods._load_entry_points()
        b = check_belief(methods._BELIEFS["outside-bayes"][0])
        c = check_belief(methods._BELIEFS["outside-constant"][0])
        d = check_belief(methods._BELIEFS["outside-straight"][0])
        import numpy as np
        from possearch.testing import check_motion, small_scenario
        from possearch.world.build import world
        from outside.motion import StraightSource
        sc = small_scenario(True)
        dr, (x, y) = sc.drift, world(sc).lkp_xy
        src = StraightSource((x, y), dr.lkp_sd_m, dr.lkp_time_s, tuple(dr.current_ms),
                             dr.current_sd_ms)
        m = check_motion(src.particles(np.random.default_rng(0), 300, 9000.0, None))
        p = check_planner(methods._PLANNERS["eastward"][0])
        (w,) = [w for w in writers("mission") if w.name == "path-txt"]
        check_writer("mission", w.write)
        from possearch import load_config
        sc = load_config("paper")
        belief = methods.make_belief(sc, "outside-constant")
        assert belief.capabilities().compiled and belief.compiled() is not None
        print(len(b), len(c), len(d), len(m), len(p))
        """)
    import os

    full = dict(os.environ, **env)
    r = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True,
                       timeout=600, env=full)  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.split() == ["13", "12", "12", "5", "2"]  # outside-bayes: + contending
    # the command line picks all three up, without touching possearch
    runs = [("outside-bayes", p) for p in ("greedy", "lookahead-2", "mcts", "lawnmower",
                                           "eastward")]  # fmt: skip
    runs += [("outside-constant", p) for p in ("greedy", "lookahead-2", "mcts")]
    runs += [("outside-straight", p) for p in ("greedy", "lawnmower", "expanding-square")]
    for belief, planner in runs:
        out = tmp_path / f"run-{belief}-{planner}"
        preset = "drift-piw" if belief == "outside-straight" else "paper"
        r = subprocess.run([sys.executable, "-m", "possearch", "run", "--preset", preset,
                            "--method", f"{belief}:{planner}", "--steps", "15",
                            "--out", str(out), "--quiet", "--no-figures"],
                           capture_output=True, text=True, timeout=600, env=full)  # fmt: skip
        assert r.returncode == 0, (belief, planner, r.stderr[-2000:])
        lines = (out / "path.txt").read_text().splitlines()
        assert len(lines) == 15
    # the drivers' specialisations for the outside record were not written to possearch's
    # cache (an index holding them could not be read where the package is not installed)
    import possearch

    pkg = Path(possearch.__file__).parent
    for index in pkg.rglob("*.nbi"):
        assert b"outside.kernels" not in index.read_bytes(), index
    r = subprocess.run([sys.executable, "-m", "possearch", "run", "--preset", "paper",
                        "--steps", "5", "--out", str(tmp_path / "plain"), "--quiet",
                        "--no-figures"], capture_output=True, text=True, timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]


@pytest.mark.slow
def test_a_broken_outside_package_is_one_line_not_a_traceback(tmp_path):
    # an installed package whose entry points cannot be loaded (its module raises, or names
    # what does not exist): every command that lists or runs methods or writers says so in one
    # line and exits 2
    src = tmp_path / "pkg"
    (src / "broken").mkdir(parents=True)
    (src / "broken" / "__init__.py").write_text("", encoding="utf-8")
    (src / "broken" / "plugin.py").write_text("raise ImportError('needs libfoo')\n",
                                              encoding="utf-8")  # fmt: skip
    (src / "pyproject.toml").write_text(textwrap.dedent("""
        [build-system]
        requires = ["setuptools>=77"]
        build-backend = "setuptools.build_meta"
        [project]
        name = "possearch-broken"
        version = "0.1"
        [project.entry-points."possearch.beliefs"]
        broken = "broken.plugin:factory"
        [project.entry-points."possearch.writers"]
        broken = "broken.plugin:writer"
        [tool.setuptools]
        packages = ["broken"]
        """), encoding="utf-8")  # fmt: skip
    site = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                        "--no-index", "--no-build-isolation", "--target", str(site), str(src)],
                       capture_output=True, text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    import os

    env = dict(os.environ, PYTHONPATH=str(site))
    for args in (["methods"], ["run", "--preset", "paper", "--steps", "3", "--out",
                               str(tmp_path / "r"), "--quiet", "--no-figures"]):  # fmt: skip
        r = subprocess.run([sys.executable, "-m", "possearch", *args], capture_output=True,
                           text=True, timeout=300, env=env)  # fmt: skip
        assert r.returncode == 2, (args, r.stderr[-2000:])
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "broken.plugin" in lines[0] and "needs libfoo" in lines[0], lines
