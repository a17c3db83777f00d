"""The benchmark table of issue 6: ``python benchmarks/run.py`` (or ``make bench``).

Measures, side by side in one run on this machine:

1. per-step time by method and area size (the paper's 100 x 90 cells and 1000 x 1000
   cells, same cell size and sensor), median over repeats;
2. missions per second (220-step paper missions, one core);
3. the naive / fast ratio per mission (benchmarks/naive.py recomputes the whole map for
   every candidate action);
4. the wall time of the full default paper experiment through the CLI (``--workers 2``),
   the first run (fills numba's on-disk cache when it is empty) and a second one;
5. peak resident memory of a 1000 x 1000-cell mission and of the 2-worker experiment
   (the sum over the process tree, sampled every 20 ms).

Timings are medians of ``--repeats`` runs; the machine is shared and noisy, so compare
ratios measured in one run rather than absolute numbers across runs.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


from benchmarks.naive import naive_mission  # noqa: E402
from possearch.config.presets import preset_dict  # noqa: E402
from possearch.config.scenario import from_dict  # noqa: E402
from possearch.mission import fly  # noqa: E402

METHODS = ["possibilistic", "bayes-true", "bayes-mid"]


def big_scenario(cells: int = 1000):
    d = preset_dict("paper")
    d["name"] = f"paper-{cells}x{cells}"
    d["area"].update(width_m=cells * 1000.0, height_m=cells * 1000.0)
    d["drone"].update(start_x_m=cells * 500.0)
    return from_dict(d)


def time_missions(sc, method: str, steps: int, repeats: int) -> list[float]:
    out = []
    for seed in range(repeats):
        t = time.perf_counter()
        fly(sc, method, seed + 1, steps=steps, stop_epsilon=0.0)
        out.append(time.perf_counter() - t)
    return out


def time_naive(sc, method: str, steps: int, repeats: int) -> list[float]:
    out = []
    for seed in range(repeats):
        t = time.perf_counter()
        naive_mission(sc, method, seed + 1, steps=steps)
        out.append(time.perf_counter() - t)
    return out


def tree_rss_kb(pid: int) -> int:
    """Resident memory of a process and all its descendants (kB), from /proc."""
    total = 0
    todo = [pid]
    seen = set()
    while todo:
        p = todo.pop()
        if p in seen:
            continue
        seen.add(p)
        try:
            with open(f"/proc/{p}/status") as fh:
                for line in fh:
                    if line.startswith("VmRSS:"):
                        total += int(line.split()[1])
            with open(f"/proc/{p}/task/{p}/children") as fh:
                todo.extend(int(c) for c in fh.read().split())
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
    return total


def run_measured(argv: list[str]) -> tuple[float, float]:
    """Wall seconds and peak tree RSS (MB) of a command."""
    t = time.perf_counter()
    p = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    peak = 0
    while p.poll() is None:
        peak = max(peak, tree_rss_kb(p.pid))
        time.sleep(0.02)
    wall = time.perf_counter() - t
    err = p.stderr.read().decode() if p.stderr else ""
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed: {err}")
    return wall, peak / 1024


MEMORY_PROBE = """
import resource, sys
sys.path.insert(0, {root!r})
from benchmarks.run import big_scenario
from possearch.mission import fly
fly(big_scenario({cells}), {method!r}, 1, steps={steps}, stop_epsilon=0.0)
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="repeats per timing (median)")
    ap.add_argument("--steps", type=int, default=220, help="steps per paper mission")
    ap.add_argument("--big-steps", type=int, default=100, help="steps per 1000x1000 mission")
    ap.add_argument("--naive-repeats", type=int, default=3)
    ap.add_argument("--no-experiment", action="store_true", help="skip targets 1 and 4b")
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "results" / "latest.json")
    a = ap.parse_args(argv)

    paper = from_dict(preset_dict("paper"))
    big = big_scenario()
    for m in METHODS:  # warm up: load or compile the kernels outside the timings
        fly(paper, m, 0, steps=3)
    res: dict = {
        "cores": os.cpu_count(),
        "machine": platform.platform(),
        "python": platform.python_version(),
        "commit": subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        ).stdout.strip(),
        "methods": {},
    }
    for m in METHODS:
        t_paper = time_missions(paper, m, a.steps, a.repeats)
        t_big = time_missions(big, m, a.big_steps, a.repeats)
        t_naive = time_naive(paper, m, a.steps, a.naive_repeats)
        res["methods"][m] = {
            "step_ms_paper": 1e3 * statistics.median(t_paper) / a.steps,
            "step_ms_1000x1000": 1e3 * statistics.median(t_big) / a.big_steps,
            "missions_per_s": 1.0 / statistics.median(t_paper),
            "naive_mission_s": statistics.median(t_naive),
            "fast_mission_s": statistics.median(t_paper),
        }
        r = res["methods"][m]
        r["area_ratio"] = r["step_ms_1000x1000"] / r["step_ms_paper"]
        r["naive_over_fast"] = r["naive_mission_s"] / r["fast_mission_s"]
        print(f"measured {m}", file=sys.stderr)
    probe = MEMORY_PROBE.format(
        root=str(ROOT), cells=1000, method="possibilistic", steps=a.big_steps
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    res["peak_rss_mb_1000x1000_mission"] = float(out.stdout.strip().splitlines()[-1])
    if not a.no_experiment:
        walls = []
        for i in range(2):
            with tempfile.TemporaryDirectory() as tmp:
                wall, peak = run_measured(
                    [
                        sys.executable,
                        "-m",
                        "possearch",
                        "experiment",
                        "--preset",
                        "paper",
                        "--workers",
                        "2",
                        "--out",
                        str(Path(tmp) / "exp"),
                        "--quiet",
                    ]
                )
            walls.append((wall, peak))
            print(f"experiment {i + 1}: {wall:.1f} s, peak {peak:.0f} MB", file=sys.stderr)
        res["experiment_wall_s_first"] = walls[0][0]
        res["experiment_wall_s"] = walls[1][0]
        res["experiment_peak_rss_mb"] = max(w[1] for w in walls)

    print(
        f"possearch benchmarks, commit {res['commit']}, {res['cores']} cores, "
        f"{res['machine']}, Python {res['python']}\n"
    )
    print(
        "| method | step, 100x90 (ms) | step, 1000x1000 (ms) | ratio | missions/s "
        "| naive mission (s) | fast mission (s) | naive/fast |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for m, r in res["methods"].items():
        print(
            f"| {m} | {r['step_ms_paper']:.3f} | {r['step_ms_1000x1000']:.3f} | "
            f"{r['area_ratio']:.2f} | {r['missions_per_s']:.1f} | {r['naive_mission_s']:.2f} "
            f"| {r['fast_mission_s']:.3f} | {r['naive_over_fast']:.0f} |"
        )
    print()
    print(
        f"peak RSS, 1000x1000 possibilistic mission: {res['peak_rss_mb_1000x1000_mission']:.0f} MB"
    )
    if not a.no_experiment:
        print(
            f"full paper experiment (100 runs x 3 methods x 220 steps, --workers 2, "
            f"figures included): {res['experiment_wall_s']:.1f} s wall "
            f"(first run {res['experiment_wall_s_first']:.1f} s), "
            f"peak RSS of the process tree {res['experiment_peak_rss_mb']:.0f} MB"
        )
    a.json.parent.mkdir(parents=True, exist_ok=True)
    a.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    sys.exit(main())
