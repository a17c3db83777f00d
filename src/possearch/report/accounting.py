"""The report's search-theory accounting (SPEC §11.2): tables of POS, its band interval, the
optimal-allocation bound and the efficiency, the sweep widths and coverage, and the
distribution of each target's time to first detection. Reads the experiment's arrays alone.

``mean_pos.csv`` has, per step k and method m, the mean over the paired runs of POS (true
curve) with its 95 % band (``m.pos``, ``m.pos.lo``, ``m.pos.hi``), the means of the band's
``POS_lo`` and ``POS_hi``, of a Bayes belief's assumed-curve POS, of the bound ``POS*`` and of
the efficiency (with its band), and the mean fraction of the true targets detected.
``diff_pos.csv`` has the paired differences of POS and of the efficiency between methods.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from possearch.accounting import ACCOUNT_COLUMNS, mission_coverage, sweep_widths
from possearch.files import atomic_write_text
from possearch.stats import mean_band
from possearch.world.build import world

#: the per-step columns the accounting reads
COLUMNS = (*ACCOUNT_COLUMNS, "targets_detected", "elapsed_s")


def _fmt(v: float) -> str:
    return f"{v:.6f}"


def detected_fraction(data: Any, method: str) -> NDArray[np.float64]:
    """``(runs, steps)``: the fraction of each run's true targets detected by step k."""
    counts = {r["run"]: r["targets"].shape[0] for r in data.run_rows if r["method"] == method}
    n = np.array([max(1, counts[r]) for r in data.runs], dtype=np.float64)
    return data.metric[method]["targets_detected"] / n[:, None]


def write_mean_pos(data: Any, path: Path) -> None:
    names = ("pos", "pos.lo", "pos.hi", "pos_band_lo", "pos_band_hi", "pos_assumed",
             "pos_bound", "efficiency", "efficiency.lo", "efficiency.hi", "detected")  # fmt: skip
    header = ["k"] + [f"{m}.{s}" for m in data.methods for s in names]
    columns: list[NDArray[np.float64]] = []
    for m in data.methods if data.runs else []:
        v = data.metric[m]
        columns.extend(mean_band(v["pos"]))
        columns.extend(np.mean(v[c], axis=0) for c in ("pos_lo", "pos_hi", "pos_assumed",
                                                      "pos_bound"))  # fmt: skip
        columns.extend(mean_band(v["efficiency"]))
        columns.append(detected_fraction(data, m).mean(axis=0))
    lines = [",".join(header)]
    for j, k in enumerate(data.k if data.runs else []):
        lines.append(",".join([str(k)] + [_fmt(c[j]) for c in columns]))
    atomic_write_text(path, "\n".join(lines) + "\n")


def write_diff_pos(data: Any, path: Path) -> None:
    pairs = list(itertools.combinations(data.methods, 2))
    header = ["k"] + [f"{a}-{b}.{c}{s}" for a, b in pairs for c in ("pos", "efficiency")
                      for s in ("", ".lo", ".hi")]  # fmt: skip
    columns: list[NDArray[np.float64]] = []
    for a, b in pairs if data.runs else []:
        for c in ("pos", "efficiency"):
            columns.extend(mean_band(data.metric[a][c] - data.metric[b][c]))
    lines = [",".join(header)]
    for j, k in enumerate(data.k if data.runs else []):
        lines.append(",".join([str(k)] + [_fmt(c[j]) for c in columns]))
    atomic_write_text(path, "\n".join(lines) + "\n")


def first_detections(data: Any, method: str) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Every true target of the paired runs: the step of its first detection (0: never) and
    that step's elapsed time (s; NaN for never)."""
    by_run = {r["run"]: r["detected"] for r in data.run_rows if r["method"] == method}
    elapsed = data.metric[method]["elapsed_s"]
    steps, times = [], []
    for i, run in enumerate(data.runs):
        k = np.asarray(by_run[run], dtype=np.int64)
        steps.append(k)
        t = np.full(k.size, np.nan)
        t[k > 0] = elapsed[i, k[k > 0] - 1]
        times.append(t)
    if not steps:
        return np.zeros(0, np.int64), np.zeros(0)
    return np.concatenate(steps), np.concatenate(times)


def quartiles(values: NDArray[np.float64]) -> tuple[float, float, float]:
    """Lower quartile, median and upper quartile, never-detected targets counted as +inf
    (order statistics, no interpolation: a quartile is +inf when a quarter never was)."""
    if values.size == 0:
        return (np.nan, np.nan, np.nan)
    q = np.quantile(values, [0.25, 0.5, 0.75], method="inverted_cdf")
    return float(q[0]), float(q[1]), float(q[2])


def _when(v: float, scale: float = 1.0, digits: int = 0) -> str:
    if np.isnan(v):
        return "-"
    return "never" if np.isinf(v) else f"{v / scale:.{digits}f}"


def coverage(data: Any, method: str) -> NDArray[np.float64]:
    """``(runs, 4)``: each paired run's path length and coverage ``C`` (true, lo, hi)."""
    w = world(data.scenario)
    legs = data.store.leg_durations(method)
    return np.array([mission_coverage(w, legs.get(r, np.zeros(0))) for r in data.runs])


def section(data: Any, ks: list[int]) -> list[str]:
    """The report's accounting section (see the module's docstring)."""
    out = ["## Search-theory accounting (SPEC §11.2)\n"]
    out.append(
        "POS: the probability that the path has detected a target placed by the prior, "
        "for the true curve, with its 95 % band over runs; the band's interval "
        "[POS_lo, POS_hi] holds whatever the curve within the Pd band; POS assumed: the "
        "curve a Bayes belief trusts; POS*: the optimal-allocation bound (Koopman, Stone) of "
        "the effort the path made available (over the whole sensing disks); efficiency = "
        "POS / POS*. Detected: the mean fraction of the true targets detected (the paper's "
        "targets are not placed by the prior, so it need not track POS).\n"
    )
    out.append("| k | method | POS | 95 % CI | [POS_lo, POS_hi] | POS assumed | POS* | "
               "efficiency | 95 % CI | detected |")  # fmt: skip
    out.append("|---|---|---|---|---|---|---|---|---|---|")
    for k in ks:
        for m in data.methods:
            v = {c: data.metric[m][c][:, k - 1 : k] for c in ACCOUNT_COLUMNS}
            p, plo, phi = (float(a[0]) for a in mean_band(v["pos"]))
            e, elo, ehi = (float(a[0]) for a in mean_band(v["efficiency"]))
            assumed = float(np.mean(v["pos_assumed"]))
            det = float(detected_fraction(data, m)[:, k - 1].mean())
            out.append(
                f"| {k} | {m} | {p:.3f} | [{plo:.3f}, {phi:.3f}] | "
                f"[{np.mean(v['pos_lo']):.3f}, {np.mean(v['pos_hi']):.3f}] | "
                f"{'-' if np.isnan(assumed) else f'{assumed:.3f}'} | "
                f"{np.mean(v['pos_bound']):.3f} | {e:.3f} | [{elo:.3f}, {ehi:.3f}] | {det:.3f} |"
            )
    out.append("")
    out.extend(best_use(data, ks))
    out.extend(detection_table(data))
    out.extend(coverage_table(data))
    return out


def best_use(data: Any, ks: list[int]) -> list[str]:
    """Which method uses its effort best (highest mean efficiency) at each checkpoint, and
    whether its lead over the runner-up is significant (paired 95 % interval)."""
    out = ["Which method uses its effort best (highest mean efficiency; the lead over the "
           "runner-up as a paired difference):\n"]  # fmt: skip
    for k in ks:
        eff = {m: data.metric[m]["efficiency"][:, k - 1] for m in data.methods}
        ranked = sorted(data.methods, key=lambda m: -float(np.mean(eff[m])))
        best = ranked[0]
        text = f"- k = {k}: {best} ({np.mean(eff[best]):.3f})"
        if len(ranked) > 1:
            second = ranked[1]
            mean, lo, hi = mean_band((eff[best] - eff[second])[:, None])
            sig = "significant" if lo[0] > 0 else "not significant"
            text += (f", ahead of {second} by {mean[0]:+.3f} [{lo[0]:+.3f}, {hi[0]:+.3f}], "
                     f"{sig}")  # fmt: skip
        out.append(text)
    out.append("")
    return out


def detection_table(data: Any) -> list[str]:
    out = [
        "Time to first detection of each true target, over the paired runs' targets "
        "(quartiles by order statistics; a target never detected counts as never):\n"
    ]
    out.append("| method | targets | never detected | step q1 / median / q3 | "
               "elapsed q1 / median / q3 (h) | median step of those detected |")  # fmt: skip
    out.append("|---|---|---|---|---|---|")
    for m in data.methods:
        k, t = first_detections(data, m)
        never = float(np.mean(k == 0)) if k.size else np.nan
        steps = quartiles(np.where(k > 0, k, np.inf).astype(np.float64))
        hours = quartiles(np.where(k > 0, t, np.inf))
        out.append(
            f"| {m} | {k.size} | {never:.1%} | "
            + " / ".join(_when(v) for v in steps)
            + " | "
            + " / ".join(_when(v, 3600.0, 2) for v in hours)
            + f" | {_when(float(np.median(k[k > 0])) if np.any(k > 0) else np.nan, 1.0, 1)} |"
        )
    out.append("")
    return out


def coverage_table(data: Any) -> list[str]:
    out = ["Path length and coverage factor C = W L / A at the last step (W of each leg's "
           "scan spacing; mean over the paired runs):\n"]  # fmt: skip
    out.append("| method | path length (km) | C (true curve) | C (band lo) | C (band hi) |")
    out.append("|---|---|---|---|---|")
    for m in data.methods:
        c = coverage(data, m)
        if c.size == 0:
            continue
        length, ct, cl, ch = c.mean(axis=0)
        out.append(f"| {m} | {length / 1e3:.0f} | {ct:.3f} | {cl:.3f} | {ch:.3f} |")
    out.append("")
    return out


def width_table(scenario: Any) -> list[str]:
    """The sweep widths of the scenario (SPEC §11.2), for the scenario section."""
    out = ["Sweep width W of a straight track (the lateral-range curve integrated over both "
           "sides, averaged over the along-track phase of the scans):\n"]  # fmt: skip
    out.append("| scan spacing (m) | W true (m) | W band lo (m) | W band hi (m) |")
    out.append("|---|---|---|---|")
    for s, (t, lo, hi) in sweep_widths(world(scenario)).items():
        out.append(f"| {s:g} | {t:.0f} | {lo:.0f} | {hi:.0f} |")
    out.append("")
    return out
