"""Issue 37's three ratios, measured side by side in one run against git worktrees.

    python benchmarks/performance.py [--before b68c37b] [--v02 c349848] [--rounds 3]

Each version runs from its own worktree (``PYTHONPATH=WORKTREE/src`` with this environment's
packages; its numba cache in its own ``__pycache__``, warmed before timing), alternated
``--rounds`` times, in fresh processes. Every version's modules are compiled to bytecode
first (``compileall``), as Python does on a first run and ``make`` does at install: where
``PYTHONDONTWRITEBYTECODE`` is set, as on these machines, a process would otherwise compile
every module from source (``--source`` measures that way, for all versions alike):

1. **accounting's share of a mission**: in HEAD, one 220-step paper mission per method (seeds
   1-5, kernels warm) with the time inside ``Accountant.scan`` and ``Accountant.row`` (the
   search-theory columns) measured per call, as a share of the mission; and the same missions'
   wall time in ``--before`` and HEAD (goal: accounting at most 10 %).
2. **the paper experiment**: ``possearch experiment --preset paper --workers 2 --out DIR
   --quiet`` (report and figures included) in a fresh directory, HEAD against 0.2 (``--v02``);
   goal: HEAD / 0.2 <= 1; HEAD's ``mean_ospa.csv`` and ``mean_pos.csv`` compared byte for
   byte with ``docs/results/paper``.
3. **a warm ``possearch run``** of one paper mission with its figures, ``--before`` against
   HEAD; goal: HEAD / before <= 0.7.

Prints one line per measure with the medians and the ratio. The machines are shared and
noisy: read the ratios, not the seconds.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
METHODS = ("possibilistic", "bayes-true", "bayes-mid")

MISSIONS = """
import json, time
from possearch import fly, load_config
sc = load_config("paper")
share = None
try:
    import possearch.accounting as acc
    scan0, row0 = acc.Accountant.scan, acc.Accountant.row
    spent = [0.0]
    def scan(self, *a):
        t = time.perf_counter(); scan0(self, *a); spent[0] += time.perf_counter() - t
    def row(self):
        t = time.perf_counter(); r = row0(self); spent[0] += time.perf_counter() - t; return r
    timed = True
except (ImportError, AttributeError):
    timed = False
out = {}
for m in %(methods)r:
    fly(sc, m, 0, 0, steps=5, stop_epsilon=0.0)  # load or compile the kernels
    walls, shares = [], []
    for seed in range(1, 6):
        if timed:
            acc.Accountant.scan, acc.Accountant.row = scan, row
            spent[0] = 0.0
        t = time.perf_counter()
        fly(sc, m, seed, 0, 220, stop_epsilon=0.0)
        w = time.perf_counter() - t
        if timed:
            acc.Accountant.scan, acc.Accountant.row = scan0, row0
            t = time.perf_counter()
            fly(sc, m, seed, 0, 220, stop_epsilon=0.0)  # the wall without the timers
            w = time.perf_counter() - t
            shares.append(spent[0] / w)
        walls.append(w)
    out[m] = [walls, shares]
print(json.dumps(out))
"""


def env_for(src: Path) -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(src))


def python(src: Path, code: str) -> str:
    r = subprocess.run([sys.executable, "-c", code], env=env_for(src), capture_output=True,
                       text=True, cwd=src.parent)  # fmt: skip
    if r.returncode != 0:
        raise RuntimeError(f"{src}: {r.stderr.strip()[-800:]}")
    return r.stdout


def command(src: Path, *args: str) -> float:
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "possearch", *args], env=env_for(src),
                       capture_output=True, text=True, cwd=src.parent)  # fmt: skip
    if r.returncode != 0:
        raise RuntimeError(f"{src}: possearch {' '.join(args)}: {r.stderr.strip()[-800:]}")
    return time.perf_counter() - t


def bytecode(src: Path, compiled: bool) -> None:
    """Compile (or remove) the bytecode of the possearch modules under ``src``."""
    if compiled:
        subprocess.run([sys.executable, "-m", "compileall", "-q", str(src / "possearch")],
                       check=True)  # fmt: skip
    else:
        for pyc in (src / "possearch").rglob("*.pyc"):
            pyc.unlink()


def worktree(rev: str, where: Path) -> Path:
    subprocess.run(["git", "worktree", "add", "-f", "--detach", str(where), rev], cwd=ROOT,
                   check=True, capture_output=True)  # fmt: skip
    return where / "src"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default="b68c37b", help="the commit before (issue 37: 0.3)")
    ap.add_argument("--v02", default="c349848", help="0.2's last commit")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--source", action="store_true",
                    help="no bytecode: every process compiles the modules from source")  # fmt: skip
    a = ap.parse_args()
    head = ROOT / "src"
    with tempfile.TemporaryDirectory() as tmp:
        trees: list[Path] = []
        try:
            before = worktree(a.before, Path(tmp) / "before")
            trees.append(before)
            v02 = worktree(a.v02, Path(tmp) / "v02")
            trees.append(v02)
            for src in (before, v02, head):
                bytecode(src, not a.source)
            for src in (before, v02, head):  # compile or load every version's kernels once
                with tempfile.TemporaryDirectory() as w:
                    command(src, "run", "--preset", "paper", "--steps", "3", "--out",
                            f"{w}/r", "--quiet", "--no-figures")  # fmt: skip
            missions: dict[str, dict[str, list]] = {"before": {}, "head": {}}
            exp: dict[str, list[float]] = {"v02": [], "head": []}
            runs: dict[str, list[float]] = {"before": [], "head": []}
            identical = []
            for _ in range(a.rounds):
                for name, src in (("before", before), ("head", head)):
                    got = json.loads(python(src, MISSIONS % {"methods": METHODS}))
                    for m, (walls, shares) in got.items():
                        w, s = missions[name].setdefault(m, [[], []])
                        w += walls
                        s += shares
                for name, src in (("v02", v02), ("head", head)):
                    with tempfile.TemporaryDirectory() as w:
                        exp[name].append(command(src, "experiment", "--preset", "paper",
                                                 "--workers", "2", "--out", f"{w}/e",
                                                 "--quiet"))  # fmt: skip
                        if name == "head":
                            paper = ROOT / "docs" / "results" / "paper"
                            identical.append(all(
                                (Path(w) / "e" / f).read_bytes() == (paper / f).read_bytes()
                                for f in ("mean_ospa.csv", "mean_pos.csv")))  # fmt: skip
                for name, src in (("before", before), ("head", head)):
                    for _ in range(2):
                        with tempfile.TemporaryDirectory() as w:
                            runs[name].append(command(src, "run", "--preset", "paper", "--out",
                                                      f"{w}/r", "--quiet"))  # fmt: skip
        finally:
            for t in trees:
                subprocess.run(["git", "worktree", "remove", "--force", str(t.parent)],
                               cwd=ROOT, capture_output=True)  # fmt: skip
    med = statistics.median
    print(f"{os.cpu_count()} cores; {a.rounds} alternated rounds; before = {a.before}, "
          f"0.2 = {a.v02}; modules {'from source' if a.source else 'as bytecode'}\n")  # fmt: skip
    print(
        "| method | mission before (ms) | mission HEAD (ms) | HEAD / before | "
        "accounting share in HEAD |"
    )
    print("|---|---|---|---|---|")
    for m in METHODS:
        b = med(missions["before"][m][0]) * 1e3
        h = med(missions["head"][m][0]) * 1e3
        share = med(missions["head"][m][1]) * 100
        print(f"| {m} | {b:.1f} | {h:.1f} | {h / b:.3f} | {share:.1f} % |")
    e02, eh = med(exp["v02"]), med(exp["head"])
    print(f"\npaper experiment (--workers 2, report and figures): 0.2 {e02:.2f} s, HEAD "
          f"{eh:.2f} s, HEAD / 0.2 = {eh / e02:.3f}; mean_ospa.csv and mean_pos.csv "
          f"byte-identical to docs/results/paper: {all(identical)}")  # fmt: skip
    rb, rh = med(runs["before"]), med(runs["head"])
    print(
        f"possearch run (warm, figures): before {rb:.2f} s, HEAD {rh:.2f} s, "
        f"HEAD / before = {rh / rb:.3f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
