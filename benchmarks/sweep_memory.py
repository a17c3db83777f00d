"""Peak resident memory of every process of a command (issue 26: the robustness sweep).

    python benchmarks/sweep_memory.py [--out DIR] [-- COMMAND ...]

Default command: ``possearch sweep --preset robustness --workers 2 --out DIR --quiet`` (the
README's robustness sweep, 14 000 missions, about 20 minutes on 2 cores). Every 0.2 s the
kernel's per-process high-water mark (``VmHWM`` in ``/proc/PID/status``, the peak RSS the
process has ever had, so a sample between two peaks loses nothing) is read for the command
and all its descendants; at the end ``getrusage(RUSAGE_CHILDREN).ru_maxrss`` (the largest
peak of any process that has been waited for) checks the sampled maximum. Prints the
parent's peak, each other process's and the wall time. Linux only.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def children(pid: int) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as fh:
            return [int(p) for p in fh.read().split()]
    except OSError:
        return []


def tree(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo.extend(children(p))
    return out


def hwm_kb(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("command", nargs="*")
    a = ap.parse_args()
    out = a.out or Path(tempfile.mkdtemp(prefix="possearch-mem-")) / "sweep"
    cmd = a.command or [sys.executable, "-m", "possearch", "sweep", "--preset", "robustness",
                        "--workers", "2", "--out", str(out), "--quiet"]  # fmt: skip
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd)
    peaks: dict[int, int] = {}
    while proc.poll() is None:
        for pid in tree(proc.pid):
            kb = hwm_kb(pid)
            if kb is not None:
                peaks[pid] = max(peaks.get(pid, 0), kb)
        time.sleep(0.2)
    wall = time.perf_counter() - t0
    waited = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    parent = peaks.pop(proc.pid, 0)
    print(f"command: {' '.join(cmd)}  (exit {proc.returncode}, {wall:.0f} s)")
    print(f"parent peak RSS: {parent / 1024:.0f} MiB")
    others = sorted(peaks.values(), reverse=True)
    print(f"other processes: {len(others)}; peaks (MiB): "
          + ", ".join(f"{kb / 1024:.0f}" for kb in others))  # fmt: skip
    print(f"largest peak of any waited-for process (getrusage): {waited / 1024:.0f} MiB")
    print("goal: every process under 1024 MiB")
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main())
