"""A sweep of 10 000 points (issue 25, class 6): how soon the first mission is committed,
how long the whole sweep and its report take, and the peak memory, HEAD against a base
commit side by side.

    python benchmarks/huge_sweep.py [--base c349848] [--side 100]

Runs ``possearch sweep`` on a small scenario (20 km x 18 km) with ``search.tau`` and
``search.zeta`` each at ``--side`` values (``side**2`` points), one run of one step per
point, one worker, in a fresh process per version (HEAD's tree and a git worktree of
``--base``, each warmed first by a one-point sweep so that no compile is timed), polling the
store for its first committed run. The machines are shared and
noisy: read the ratios.
"""

from __future__ import annotations

import argparse
import os
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import tomli_w

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def measure(src: Path, tmp: Path, side: int, tag: str) -> dict[str, float]:
    from tests.conftest import small_dict

    cfg = tmp / "small.toml"
    cfg.write_text(tomli_w.dumps(small_dict()))
    values = ",".join(f"{0.5 + i * 0.4 / side:.5f}" for i in range(side))
    out = tmp / f"sweep-{tag}"
    env = {**os.environ, "PYTHONPATH": str(src)}
    cmd = [sys.executable, "-m", "possearch", "sweep", "--config", str(cfg), "--set",
           f"search.tau={values}", "--set", f"search.zeta={values}", "--methods",
           "possibilistic", "--runs", "1", "--steps", "1", "--workers", "1", "--out", str(out),
           "--quiet", "--no-figures"]  # fmt: skip
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    first = float("nan")
    peak = 0.0
    db = out / "runs.sqlite"
    while proc.poll() is None:
        try:  # the high-water mark of the sweep's process (one worker: it flies in-process)
            with open(f"/proc/{proc.pid}/status", encoding="ascii") as fh:
                hwm = [ln for ln in fh if ln.startswith("VmHWM:")]
            peak = max(peak, int(hwm[0].split()[1]) / 1024) if hwm else peak
        except OSError:
            pass
        if first != first and db.exists():
            try:
                with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as conn:
                    if conn.execute("SELECT count(*) FROM runs").fetchone()[0]:
                        first = time.perf_counter() - t0
            except sqlite3.Error:
                pass
        time.sleep(0.2)
    total = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{tag}: the sweep failed: {proc.stderr.read().decode()[-500:]}")
    return {"first": first, "total": total, "peak": peak}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default="c349848", help="the commit to compare with")
    ap.add_argument("--side", type=int, default=100, help="values per axis (side**2 points)")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="possearch-huge-") as t:
        tmp = Path(t)
        wt = tmp / "base"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(wt), a.base],
                       check=True, capture_output=True)  # fmt: skip
        try:
            for src, tag in ((ROOT / "src", "warm-head"), (wt / "src", "warm-base")):
                measure(src, tmp, 1, tag)  # compile (or load) each version's kernels first
            head = measure(ROOT / "src", tmp, a.side, "head")
            base = measure(wt / "src", tmp, a.side, "base")
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(wt)],
                           check=False, capture_output=True)  # fmt: skip
    print(f"| {a.side**2} points, 1 run x 1 step each | HEAD | {a.base} | HEAD / {a.base} |")
    print("|---|---|---|---|")
    for key, what in (("first", "first run committed (s)"), ("total", "sweep and report (s)"),
                      ("peak", "peak RSS of the sweep's process (MiB)")):  # fmt: skip
        print(f"| {what} | {head[key]:.1f} | {base[key]:.1f} | {head[key] / base[key]:.2f} |")


if __name__ == "__main__":
    main()
