"""Cold start: the first ``possearch run`` and the first 2-worker experiment with an empty
numba cache, HEAD against a base commit, side by side (issue 20).

    python benchmarks/cold_start.py [--base c349848] [--repeats 2]

Checks out ``--base`` (default: the last 0.2 commit) in a temporary git worktree and runs,
alternating HEAD and base in fresh processes, each with its own empty ``NUMBA_CACHE_DIR``:

- ``possearch run --preset paper`` (one paper mission and its figures), cold, then warm;
- ``possearch experiment --preset paper --runs 2 --steps 20 --workers 2``, cold;

and prints the wall times, the compile share of the cold run (cold minus warm) and the
ratios HEAD / base. The machines are shared and noisy: read the ratios.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def timed(src: Path, args: list[str], cache: Path, out: Path) -> float:
    env = {**os.environ, "PYTHONPATH": str(src), "NUMBA_CACHE_DIR": str(cache)}
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "possearch", *args, "--out", str(out), "--quiet"],
                   env=env, check=True, stdout=subprocess.DEVNULL)  # fmt: skip
    return time.perf_counter() - t0


def measure(src: Path, tmp: Path, tag: str) -> dict[str, float]:
    cache = Path(tempfile.mkdtemp(prefix=f"numba-{tag}-", dir=tmp))
    run = ["run", "--preset", "paper"]
    cold = timed(src, run, cache, Path(tempfile.mkdtemp(dir=tmp)) / "r")
    warm = timed(src, run, cache, Path(tempfile.mkdtemp(dir=tmp)) / "r")
    cache2 = Path(tempfile.mkdtemp(prefix=f"numba-{tag}-", dir=tmp))
    exp = ["experiment", "--preset", "paper", "--runs", "2", "--steps", "20", "--workers", "2"]
    first = timed(src, exp, cache2, Path(tempfile.mkdtemp(dir=tmp)) / "e")
    return {"run cold": cold, "run warm": warm, "compile share": cold - warm,
            "experiment cold": first}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="c349848")
    ap.add_argument("--repeats", type=int, default=2)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        base = tmp / "base"
        subprocess.run(["git", "worktree", "add", "--detach", str(base), a.base], cwd=ROOT,
                       check=True, capture_output=True)  # fmt: skip
        try:
            rows: dict[str, list[dict[str, float]]] = {"HEAD": [], a.base: []}
            for _ in range(a.repeats):  # alternated, so both see the same machine
                rows["HEAD"].append(measure(ROOT / "src", tmp, "head"))
                rows[a.base].append(measure(base / "src", tmp, "base"))
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT,
                           check=False, capture_output=True)  # fmt: skip
    keys = list(rows["HEAD"][0])
    print(f"| what (median of {a.repeats}, s) | HEAD | {a.base} | HEAD / {a.base} |")
    print("|---|---|---|---|")
    for k in keys:
        h = statistics.median(r[k] for r in rows["HEAD"])
        b = statistics.median(r[k] for r in rows[a.base])
        print(f"| {k} | {h:.1f} | {b:.1f} | {h / b:.2f} |")


if __name__ == "__main__":
    main()
