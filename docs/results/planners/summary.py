"""The planner study's tables (docs/results/planners/README.md) from its database.

    python docs/results/planners/summary.py DIR     # DIR holds runs.sqlite

Final and intermediate mean OSPA per method, each planner's paired difference to greedy on
the same belief, the decisions' cost, how many runs ever end a step outside S, and the
search-theory accounting (SPEC §11.2): mean POS and efficiency at k = 50, 100, 220 and each
planner's paired POS difference to greedy.
"""

from __future__ import annotations

import sqlite3
import sys
from pathlib import Path

import numpy as np

from possearch.report.tables import load
from possearch.stats import mean_band
from possearch.world.build import world

PLANNERS = ("lookahead-3", "mcts", "lawnmower")


def band(x) -> tuple[float, float, float]:
    m, lo, hi = mean_band(np.asarray(x, dtype=np.float64)[:, None])
    return float(m[0]), float(lo[0]), float(hi[0])


def main(out: Path) -> None:
    data = load(out)
    try:
        sc, runs = data.scenario, data.runs
        width, height = world(sc).extent
        conn = sqlite3.connect(f"file:{out / 'runs.sqlite'}?mode=ro", uri=True)
        print("| method | OSPA k = 50 | k = 100 | k = 220 [95 %] | true pos. | false pos. | "
              "detected | scans per decision | runs leaving S |")  # fmt: skip
        print("|---|---|---|---|---|---|---|---|---|")
        for m in data.methods:
            d = data.metric[m]
            o = d["ospa_m"] / 1e3
            f = band(o[:, -1])
            rows = conn.execute(
                "SELECT run FROM steps WHERE point = 0 AND method = ? AND "
                "(x_m < 0 OR x_m > ? OR y_m < 0 OR y_m > ?) GROUP BY run",
                (m, width, height),
            ).fetchall()
            left = len({r for (r,) in rows} & set(runs))
            print(f"| {m} | {o[:, 49].mean():.2f} | {o[:, 99].mean():.2f} | {f[0]:.2f} "
                  f"[{f[1]:.2f}, {f[2]:.2f}] | {d['true_positives'][:, -1].mean():.1f} | "
                  f"{d['false_positives'][:, -1].mean():.1f} | "
                  f"{d['targets_detected'][:, -1].mean():.1f} | "
                  f"{d['planner_evaluations'].mean():.0f} | {left} |")  # fmt: skip
        print()
        print("| belief | planner minus greedy (km) | k = 50 | k = 100 | k = 220 | "
              "targets detected at k = 220 |")  # fmt: skip
        print("|---|---|---|---|---|---|")
        for b in dict.fromkeys(m.split(":")[0] for m in data.methods):
            g = data.metric[b]
            for p in PLANNERS:
                m = f"{b}:{p}"
                if m not in data.metric:
                    continue
                cells = []
                for k in (50, 100, 220):
                    diff = (data.metric[m]["ospa_m"][:, k - 1] - g["ospa_m"][:, k - 1]) / 1e3
                    cells.append("{:+.2f} [{:+.2f}, {:+.2f}]".format(*band(diff)))
                det = band(data.metric[m]["targets_detected"][:, -1] - g["targets_detected"][:, -1])
                print(f"| {b} | {p} | " + " | ".join(cells)
                      + " | {:+.1f} [{:+.1f}, {:+.1f}] |".format(*det))  # fmt: skip
        print()
        print("| method | POS k = 50 | k = 100 | k = 220 [95 %] | [POS_lo, POS_hi] at 220 | "
              "efficiency k = 50 | k = 100 | k = 220 | "
              "POS minus greedy at 50 / 100 / 220 |")  # fmt: skip
        print("|---|---|---|---|---|---|---|---|---|")
        for m in data.methods:
            d = data.metric[m]
            pos, eff = d["pos"], d["efficiency"]
            f = band(pos[:, -1])
            b = m.split(":")[0]
            vs = "-"
            if m != b:
                g = data.metric[b]["pos"]
                vs = " / ".join("{:+.3f} [{:+.3f}, {:+.3f}]".format(
                    *band(pos[:, k - 1] - g[:, k - 1])) for k in (50, 100, 220))  # fmt: skip
            print(f"| {m} | {pos[:, 49].mean():.3f} | {pos[:, 99].mean():.3f} | {f[0]:.3f} "
                  f"[{f[1]:.3f}, {f[2]:.3f}] | [{d['pos_lo'][:, -1].mean():.3f}, "
                  f"{d['pos_hi'][:, -1].mean():.3f}] | {eff[:, 49].mean():.3f} | "
                  f"{eff[:, 99].mean():.3f} | {eff[:, -1].mean():.3f} | {vs} |")  # fmt: skip
        conn.close()
    finally:
        data.store.close()


if __name__ == "__main__":
    main(Path(sys.argv[1]))
