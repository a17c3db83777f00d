"""A warm ``possearch run`` of one paper mission and the share of each part (issue 26).

    python benchmarks/warm_run.py [--repeats 5]

Wall time of the command (figures, and ``--no-figures``) in fresh processes, alternated,
medians; then, in one process, the time of each phase and of each output writer as the
command runs them (imports, config, the mission, each writer; the figures drawn by the
forked painter as ``possearch run`` does).
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

PHASES = r"""
import time
t0 = time.perf_counter()
import possearch.cli as cli
from possearch.mission import fly
from possearch.outputs import MissionRecorder
from possearch.outputs.mission import MissionOutput
from possearch.outputs.registry import writers
from possearch.report.plotting import pd_png
from pathlib import Path
t1 = time.perf_counter()
sc = cli.load_scenario("paper", None, [])
out = Path(OUT)
out.mkdir()
painter = cli._painter(True)
painter.early(pd_png, sc, out / "pd.png")
t2 = time.perf_counter()
rec = MissionRecorder(sc, sc.search.max_steps)
res = fly(sc, "possibilistic", 0, 0, None, stop_epsilon=0.0, on_step=rec)
t3 = time.perf_counter()
ctx = MissionOutput(out, res, sc, 0, rec, True, 0, painter)
parts = []
for w in writers("mission"):
    s = time.perf_counter()
    w.write(ctx)
    parts.append((w.name, time.perf_counter() - s))
painter.close()
t4 = time.perf_counter()
print(f"| imports | {t1 - t0:.3f} |")
print(f"| config, painter forked | {t2 - t1:.3f} |")
print(f"| the mission (220 steps, kernels loaded from the cache) | {t3 - t2:.3f} |")
for name, s in parts:
    if s >= 0.001:
        print(f"| writer {name} | {s:.3f} |")
print(f"| total in process | {t4 - t0:.3f} |")
"""


def wall(args: list[str]) -> float:
    out = Path(tempfile.mkdtemp(prefix="possearch-warm-")) / "run"
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "possearch", "run", "--preset", "paper", "--out",
                    str(out), "--quiet", *args], check=True, cwd=ROOT)  # fmt: skip
    dt = time.perf_counter() - t
    shutil.rmtree(out.parent)
    return dt


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    wall([])  # warm the cache
    times: dict[str, list[float]] = {"figures": [], "--no-figures": []}
    for _ in range(a.repeats):
        times["figures"].append(wall([]))
        times["--no-figures"].append(wall(["--no-figures"]))
    print("| possearch run --preset paper (warm) | median (s) | runs |")
    print("|---|---|---|")
    for k, v in times.items():
        print(f"| {k} | {statistics.median(v):.2f} | {', '.join(f'{x:.2f}' for x in v)} |")
    out = Path(tempfile.mkdtemp(prefix="possearch-phases-")) / "run"
    print("\n| phase (one process) | s |\n|---|---|")
    code = PHASES.replace("OUT", repr(str(out)))
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
    shutil.rmtree(out.parent)
    return 0


if __name__ == "__main__":
    sys.exit(main())
