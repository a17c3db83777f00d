"""mcts budgets against lookahead (issue 26): the cost of a decision and the quality per cost.

    python benchmarks/mcts_budget.py                      # cost: ms per decision, iterations/s
    python benchmarks/mcts_budget.py --quality DIR        # + the final OSPA of 40 jittered runs

Cost: map states of a bayes-true greedy mission on the paper preset (after 20, 60, 100, 160
steps); every planner decides from the same states (median of the four, after a warm-up).
mcts's unit is iterations per second (one iteration: a selection, an expansion and a
rollout of depth ``planner.depth``).

Quality: ``possearch sweep`` of ``bayes-true:mcts`` over ``planner.iterations`` = 250, 1 000,
4 000 and ``possearch experiment`` of ``bayes-true`` (greedy), ``bayes-true:lookahead-2`` and
``-3``, each 40 runs of the paper preset with the start jittered by 5 km and 30 degrees
(seed 0: run i has the same start and targets in both studies, so the differences are
paired). The studies are made in DIR (``--resume``d if there); the table reads their
databases.
"""

from __future__ import annotations

import argparse
import sqlite3
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks.planners import states  # noqa: E402
from possearch import load_config  # noqa: E402
from possearch.planning.base import PlanView  # noqa: E402
from possearch.planning.greedy import GreedyPlanner  # noqa: E402
from possearch.planning.lookahead import LookaheadPlanner  # noqa: E402
from possearch.planning.mcts import TreeSearchPlanner  # noqa: E402
from possearch.world.build import world  # noqa: E402

BUDGETS = (250, 1000, 4000)
JITTER = ["--set", "drone.start_jitter_m=5000", "--set", "drone.start_jitter_deg=30"]


def costs() -> dict[str, float]:
    """Median ms per decision of each planner on the same states."""
    sc = load_config("paper")
    w = world(sc)
    planners = {"greedy": GreedyPlanner(), "lookahead-2": LookaheadPlanner(2),
                "lookahead-3": LookaheadPlanner(3)}  # fmt: skip
    for n in BUDGETS:
        planners[f"mcts {n}"] = TreeSearchPlanner(3, n)
    grabbed = states(sc, "bayes-true", at=(20, 60, 100, 160))
    out = {}
    for name, planner in planners.items():
        times = []
        for belief, pose in grabbed:
            poses = pose[None].copy()
            poses.setflags(write=False)
            view = PlanView(w.grid, poses, 0, sc.drone.speed_mps, w.actions, belief,
                            sc.search.tie_tolerance)  # fmt: skip
            planner.plan(view, np.random.default_rng(0))  # warm
            t = time.perf_counter()
            planner.plan(view, np.random.default_rng(1))
            times.append(time.perf_counter() - t)
        out[name] = statistics.median(times) * 1e3
    return out


def studies(d: Path, runs: int, workers: int) -> None:
    """Make (or finish) the two studies in ``d``."""
    base = [sys.executable, "-m", "possearch"]
    common = [*JITTER, "--runs", str(runs), "--workers", str(workers), "--quiet", "--resume",
              "--no-figures"]  # fmt: skip
    its = ",".join(str(n) for n in BUDGETS)
    cmds = [
        [*base, "sweep", "--preset", "paper", "--set", f"planner.iterations={its}",
         "--methods", "bayes-true:mcts", "--out", str(d / "mcts"), *common],
        [*base, "experiment", "--preset", "paper", "--methods",
         "bayes-true,bayes-true:lookahead-2,bayes-true:lookahead-3", "--out",
         str(d / "lookahead"), *common],
    ]  # fmt: skip
    for cmd in cmds:
        t = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=ROOT)
        print(f"# {' '.join(cmd[2:])}: {time.perf_counter() - t:.0f} s", file=sys.stderr)


def finals(db: Path) -> dict[str, dict[int, float]]:
    """OSPA (m) at the last step of each run, by point label and method."""
    con = sqlite3.connect(db)
    labels = dict(con.execute("SELECT point, label FROM points"))
    last = con.execute("SELECT MAX(k) FROM steps").fetchone()[0]
    out: dict[str, dict[int, float]] = {}
    for point, method, run, ospa in con.execute(
        "SELECT point, method, run, ospa_m FROM steps WHERE k = ? AND drone = 0", (last,)
    ):
        name = method if not labels[point] else f"{method} {labels[point]}"
        out.setdefault(name, {})[int(run)] = float(ospa)
    con.close()
    return out


def band(x: np.ndarray) -> tuple[float, float, float]:
    m = float(np.mean(x))
    h = 1.96 * float(np.std(x, ddof=1)) / np.sqrt(len(x)) if len(x) > 1 else float("nan")
    return m, m - h, m + h


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quality", type=Path, default=None, metavar="DIR")
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--summarize",
        action="store_true",
        help="with --quality: only read the studies in DIR (any finished runs)",
    )
    a = ap.parse_args()
    ms = costs()
    print("| planner | decision (ms) | ratio to greedy | iterations / s |")
    print("|---|---|---|---|")
    for name, v in ms.items():
        rate = f"{int(name.split()[1]) / (v / 1e3):,.0f}" if name.startswith("mcts") else "-"
        print(f"| {name} | {v:.1f} | {v / ms['greedy']:.0f} | {rate} |")
    if a.quality is None:
        return 0
    if not a.summarize:
        studies(a.quality, a.runs, a.workers)
    res: dict[str, dict[int, float]] = {}
    for db in sorted(a.quality.glob("*/runs.sqlite")):
        res |= finals(db)
    greedy = res["bayes-true"]
    common = set.intersection(*(set(v) for v in res.values()))
    print(f"\n{len(common)} runs finished by every method (paired)")
    print()
    print("| method | decision (ms) | final OSPA (km) [95 %] | minus greedy (km) [95 %] |")
    print("|---|---|---|---|")
    for name in sorted(res, key=lambda n: (not n.startswith("bayes-true:l"), n)):
        runs = sorted(common)
        x = np.array([res[name][r] for r in runs]) / 1e3
        dx = x - np.array([greedy[r] for r in runs]) / 1e3
        key = "greedy" if name == "bayes-true" else name.split(":", 1)[1].split()[0]
        if key == "mcts":
            key = f"mcts {name.rsplit('=', 1)[1]}"
        m, lo, hi = band(x)
        dm, dlo, dhi = band(dx)
        print(f"| {name} | {ms.get(key, float('nan')):.1f} | {m:.2f} [{lo:.2f}, {hi:.2f}] | "
              f"{dm:+.2f} [{dlo:+.2f}, {dhi:+.2f}] |")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
