"""Compare a 0.2 experiment database with a 0.1 one of the same experiment (issue 9).

    python benchmarks/compare_01.py OLD/runs.sqlite NEW/runs.sqlite

Counts the (method, run) missions whose path changed (any step's action differs) and prints
the change of each method's final mean OSPA; every 0.1 column of an unchanged mission must be
byte-identical (reported if not).
"""

from __future__ import annotations

import sqlite3
import sys

import numpy as np

COLUMNS = ("turn_rate_rad_s", "duration_s", "x_m", "y_m", "information", "ospa_m",
           "n_estimates", "true_positives", "n_reports")  # fmt: skip


def load(path: str, drone: bool) -> dict[tuple[str, int], np.ndarray]:
    conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    where = " WHERE drone = 0" if drone else ""
    rows = conn.execute(
        f"SELECT method, run, k, {', '.join(COLUMNS)} FROM steps{where} ORDER BY method, run, k"
    ).fetchall()
    out: dict[tuple[str, int], list] = {}
    for m, r, _k, *vals in rows:
        out.setdefault((m, r), []).append(vals)
    return {key: np.asarray(v, dtype=np.float64) for key, v in out.items()}


def main(old_db: str, new_db: str) -> None:
    old, new = load(old_db, False), load(new_db, True)
    assert old.keys() == new.keys(), "the databases hold different missions"
    changed: dict[str, int] = {}
    not_identical = 0
    for key in sorted(old):
        a, b = old[key], new[key]
        path_changed = not np.array_equal(a[:, :2], b[:, :2])
        changed[key[0]] = changed.get(key[0], 0) + path_changed
        if not path_changed and not np.array_equal(a, b):
            not_identical += 1
    print(f"missions: {len(old)}; path changed: {sum(changed.values())} "
          f"({', '.join(f'{m} {n}' for m, n in changed.items())}); "
          f"unchanged paths with any other value different: {not_identical}")  # fmt: skip
    for m in sorted({k[0] for k in old}):
        fo = np.mean([old[k][-1, 5] for k in old if k[0] == m])
        fn = np.mean([new[k][-1, 5] for k in new if k[0] == m])
        print(
            f"{m}: final mean OSPA {fo / 1e3:.3f} km (0.1) -> {fn / 1e3:.3f} km (0.2), "
            f"change {(fn - fo) / 1e3:+.3f} km"
        )


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
