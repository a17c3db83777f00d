"""A sweep's tables, figures and ``report.md``, read from its database alone.

Per point and method: the final mean OSPA (at the last step) and the mean OSPA over steps
1..K, each with its 95 % t-band over runs; counts at the last step. Regret is a method's
OSPA minus the best method's at the same point (best: the lowest mean), with the band of
the per-run paired differences. Everything is read from ``runs.sqlite``, so ``possearch
report DIR`` re-creates the tables of ``possearch sweep`` byte for byte.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from possearch.accounting import sweep_widths
from possearch.experiment.store import Store
from possearch.files import atomic_write_text, own_directory
from possearch.report import plotting, plotting_studies
from possearch.report.tables import ExperimentData, load, open_store
from possearch.stats import mean_band, significant
from possearch.world.build import world
from possearch.world.sensor import Curve, range_grid
from possearch.writers import StudyOutput, register_writer, writers

#: the fixed-curve Bayes methods and the band curve each one assumes
FIXED_CURVE = {"bayes-lo": "lo", "bayes-mid": "mid", "bayes-hi": "hi"}


@dataclass
class SweepData:
    """Every point of a sweep: its axis values and its per-run final and mean OSPA."""

    meta: dict[str, str]
    axes: list[dict[str, Any]]  # name, keys, levels
    labels: list[str]
    levels: list[tuple[int, ...]]
    methods: list[str]
    points: list[ExperimentData]
    final: list[dict[str, NDArray[np.float64]]]  # per point: method -> (runs,)
    average: list[dict[str, NDArray[np.float64]]]

    def best(self, p: int, which: str = "final") -> str:
        values = self.final[p] if which == "final" else self.average[p]
        means = {m: float(values[m].mean()) if values[m].size else np.inf for m in self.methods}
        return min(self.methods, key=lambda m: means[m])  # ties: the first listed


def _levels(axes: list[dict[str, Any]], n: int) -> list[tuple[int, ...]]:
    import itertools

    out = list(itertools.product(*(range(len(a["levels"])) for a in axes)))
    return out if axes else [()] * n


def load_sweep(out: Path, store: Store) -> SweepData:
    meta = store.meta()
    axes = json.loads(meta["axes"]) if meta["axes"] else []
    rows = store.points()
    done = store.done()
    points = [load(out, store, p, rows, done) for p in range(len(rows))]
    methods = meta["methods"].split(",")
    final, average = [], []
    for d in points:
        final.append({m: d.metric[m]["ospa_m"][:, -1] for m in methods})
        average.append({m: d.metric[m]["ospa_m"].mean(axis=1) for m in methods})
    return SweepData(meta, axes, [label for label, _ in rows], _levels(axes, len(rows)),
                     methods, points, final, average)  # fmt: skip


def _f(v: float) -> str:
    return f"{v:.6f}"


def _axis_header(data: SweepData) -> list[str]:
    return [k for a in data.axes for k in a["keys"]]


def _axis_values(data: SweepData, p: int) -> list[str]:
    """The point's axis values as CSV fields (quoted as RFC 4180 says where a value holds a
    comma or a quote: a whole table as an axis level is JSON with commas)."""
    out = []
    for a, i in zip(data.axes, data.levels[p], strict=True):
        out += [_csv_field(_cell(v)) for v in a["levels"][i]]
    return out


def _csv_field(text: str) -> str:
    if any(ch in text for ch in ',"\n\r'):
        return '"' + text.replace('"', '""') + '"'
    return text


def _cell(v: Any) -> str:
    return v if isinstance(v, str) else json.dumps(v)


def _band(values: NDArray[np.float64]) -> tuple[float, float, float]:
    mean, lo, hi = mean_band(values[:, None])
    return float(mean[0]), float(lo[0]), float(hi[0])


def write_sweep_csv(data: SweepData, path: Path) -> None:
    header = ["point", *_axis_header(data), "method", "runs"]
    header += [f"{c}{s}" for c in ("final_ospa_m", "avg_ospa_m") for s in ("", "_lo", "_hi")]
    header += ["true_positives", "false_positives", "targets_detected"]
    header += [f"final_{c}{s}" for c in ("pos", "efficiency") for s in ("", "_lo", "_hi")]
    header += ["final_pos_band_lo", "final_pos_band_hi", "final_pos_bound"]
    lines = [",".join(header)]
    for p, d in enumerate(data.points):
        for m in data.methods:
            row = [str(p), *_axis_values(data, p), m, str(len(d.runs))]
            for values in (data.final[p][m], data.average[p][m]):
                row += [_f(v) for v in _band(values)]
            row += [_f(float(d.metric[m][c][:, -1].mean())) if d.runs else "nan"
                    for c in ("true_positives", "false_positives", "targets_detected")]  # fmt: skip
            for c in ("pos", "efficiency"):
                row += [_f(v) for v in _band(d.metric[m][c][:, -1])]
            row += [_f(float(d.metric[m][c][:, -1].mean())) if d.runs else "nan"
                    for c in ("pos_lo", "pos_hi", "pos_bound")]  # fmt: skip
            lines.append(",".join(row))
    atomic_write_text(path, "\n".join(lines) + "\n")


def regret(data: SweepData, p: int, m: str, which: str = "final") -> tuple[float, float, float]:
    """Mean and 95 % band of ``m``'s OSPA minus the best method's at point ``p`` (paired)."""
    values = data.final[p] if which == "final" else data.average[p]
    best = data.best(p, which)
    return _band(values[m] - values[best])


def pos_shortfall(data: SweepData, p: int, m: str) -> tuple[str, float, float, float]:
    """The method of highest final mean POS at point ``p``, and the mean and 95 % band of
    its final POS minus ``m``'s (paired)."""
    d = data.points[p]
    pos = {n: d.metric[n]["pos"][:, -1] for n in data.methods}
    best = max(data.methods, key=lambda n: float(pos[n].mean()) if pos[n].size else -np.inf)
    return (best, *_band(pos[best] - pos[m]))


def write_regret_csv(data: SweepData, path: Path) -> None:
    header = ["point", *_axis_header(data), "method", "best_final", "best_avg"]
    header += [f"{c}{s}" for c in ("regret_final_m", "regret_avg_m") for s in ("", "_lo", "_hi")]
    header += ["best_pos", "pos_shortfall", "pos_shortfall_lo", "pos_shortfall_hi"]
    lines = [",".join(header)]
    for p in range(len(data.points)):
        for m in data.methods:
            row = [str(p), *_axis_values(data, p), m, data.best(p), data.best(p, "avg")]
            for which in ("final", "avg"):
                row += [_f(v) for v in regret(data, p, m, which)]
            best, *short = pos_shortfall(data, p, m)
            row += [best, *(_f(v) for v in short)]
            lines.append(",".join(row))
    atomic_write_text(path, "\n".join(lines) + "\n")


def _matched(d: ExperimentData, method: str) -> bool:
    """Whether a fixed-curve Bayes method assumes the true curve at this point."""
    s = d.scenario.sensor
    band = world(d.scenario).band
    curves: dict[str, Curve] = {"lo": band.lo, "mid": band.mid, "hi": band.hi}
    curve = curves[FIXED_CURVE[method]]
    r = range_grid(s.max_range_m, 401)
    return bool(np.max(np.abs(curve(r) - world(d.scenario).true_curve(r))) < 1e-9)


def write_sweep_report(data: SweepData, path: Path) -> None:
    meta = data.meta
    n_points = len(data.points)
    runs = [len(d.runs) for d in data.points]
    lines: list[str] = []
    add = lines.append
    add("# possearch sweep report\n")
    add(
        f"{n_points} points x {len(data.methods)} methods ({', '.join(data.methods)}) x "
        f"{min(runs) if runs else 0}"
        + (f"-{max(runs)}" if runs and max(runs) != min(runs) else "")
        + f" paired runs x {meta['steps']} steps; seed {meta['seed']} (run i has the same "
        f"targets and start jitter at every point); possearch {meta['version']} (commit "
        f"{meta['git_commit'][:12]}). OSPA in km; bands are 95 % t-intervals over runs; "
        "regret is a method's OSPA minus the best method's at the same point, paired over "
        "runs.\n"
    )
    add("Axes: " + ("; ".join(
        f"`{a['name']}` = " + ", ".join(
            "/".join(_cell(v) for v in lv) for lv in a["levels"]) for a in data.axes
    ) or "none (one point)") + ".\n")  # fmt: skip
    if not all(runs):
        add("Some points have no run complete for every method yet.\n")
        atomic_write_text(path, "\n".join(lines))
        return
    add("## Each method over the sweep (final mean OSPA at the last step)\n")
    add("| method | worst case (km) | at | mean regret (km) | max regret (km) | wins |")
    add("|---|---|---|---|---|---|")
    worst: dict[str, float] = {}
    largest_regret: dict[str, float] = {}
    wins: dict[str, list[int]] = {m: [] for m in data.methods}
    for p in range(n_points):
        wins[data.best(p)].append(p)
    for m in data.methods:
        means = [float(data.final[p][m].mean()) for p in range(n_points)]
        regrets = [regret(data, p, m)[0] for p in range(n_points)]
        at = int(np.argmax(means))
        worst[m] = means[at]
        largest_regret[m] = max(regrets)
        add(
            f"| {m} | {means[at] / 1e3:.2f} | {data.labels[at] or 'the only point'} | "
            f"{np.mean(regrets) / 1e3:.2f} | {max(regrets) / 1e3:.2f} | "
            f"{len(wins[m])} of {n_points} |"
        )
    minimax = min(data.methods, key=lambda m: worst[m])
    least = min(data.methods, key=lambda m: largest_regret[m])
    add(
        f"\n**Minimax method** (lowest worst-case final mean OSPA): **{minimax}** "
        f"({worst[minimax] / 1e3:.2f} km). **Minimax-regret method** (lowest largest regret, "
        f"the loss against the best method of each point): **{least}** "
        f"({largest_regret[least] / 1e3:.2f} km).\n"
    )
    add("## Where each method wins\n")
    for m in data.methods:
        if wins[m]:
            add(f"- **{m}**: " + ", ".join(f"`{data.labels[p] or 'the only point'}`"
                                           for p in wins[m]))  # fmt: skip
    add("")
    add("## Every point (final mean OSPA, km; best in bold)\n")
    add("| point | " + " | ".join(data.methods) + " |")
    add("|---|" + "---|" * len(data.methods))
    for p in range(n_points):
        best = data.best(p)
        cells = []
        for m in data.methods:
            mean, lo, hi = _band(data.final[p][m])
            text = f"{mean / 1e3:.2f} [{lo / 1e3:.2f}, {hi / 1e3:.2f}]"
            cells.append(f"**{text}**" if m == best else text)
        add(f"| {data.labels[p] or 'the only point'} | " + " | ".join(cells) + " |")
    add("")
    add("## Every point (final mean POS and efficiency POS / POS*, SPEC §11.2; highest POS in "
        "bold)\n")  # fmt: skip
    add("| point | " + " | ".join(data.methods) + " |")
    add("|---|" + "---|" * len(data.methods))
    for p in range(n_points):
        d = data.points[p]
        best = pos_shortfall(data, p, data.methods[0])[0]
        cells = []
        for m in data.methods:
            pos, lo, hi = _band(d.metric[m]["pos"][:, -1])
            eff = float(d.metric[m]["efficiency"][:, -1].mean())
            text = f"{pos:.3f} [{lo:.3f}, {hi:.3f}], eff. {eff:.3f}"
            cells.append(f"**{text}**" if m == best else text)
        add(f"| {data.labels[p] or 'the only point'} | " + " | ".join(cells) + " |")
    add("")
    add("## Sweep widths at each point (SPEC §11.2, metres)\n")
    add("| point | scan spacing (m) | W true | W band lo | W band hi |")
    add("|---|---|---|---|---|")
    for p in range(n_points):
        for spacing, (t, lo, hi) in sweep_widths(world(data.points[p].scenario)).items():
            add(f"| {data.labels[p] or 'the only point'} | {spacing:g} | {t:.0f} | {lo:.0f} | "
                f"{hi:.0f} |")  # fmt: skip
    add("")
    if data.points and data.points[0].scenario.drift is not None:
        from possearch.report.drift import sweep_section

        lines.extend(sweep_section(data))
    lines.extend(claims(data))
    atomic_write_text(path, "\n".join(lines) + "\n")


def claims(data: SweepData) -> list[str]:
    """The paper's robustness claims, checked at every point (final OSPA, paired)."""
    out = ["## The paper's claims at each point\n"]
    ms = set(data.methods)
    fixed = [m for m in FIXED_CURVE if m in ms]
    if not {"possibilistic", "bayes-true"} <= ms:
        out.append("The claims compare possibilistic with bayes-true; this sweep lacks one.\n")
        return out
    out.append(
        "A: *possibilistic is close to Bayes-matched*: possibilistic minus bayes-true is not "
        "significantly above 0. B: *mismatched Bayes is clearly worse than possibilistic*: "
        "every fixed-curve Bayes method whose curve is not the true one at that point "
        "(" + (", ".join(fixed) or "none in this sweep") + ") is significantly worse than "
        "possibilistic. Differences in km with 95 % paired bands.\n"
    )
    out.append("| point | poss - true | A | mismatched - poss | B |")
    out.append("|---|---|---|---|---|")
    held = {"A": 0, "B": 0}
    for p, d in enumerate(data.points):
        f = data.final[p]
        mean, lo, hi = _band(f["possibilistic"] - f["bayes-true"])
        a_ok = lo <= 0
        mism = [m for m in fixed if not _matched(d, m)]
        parts, b_ok = [], bool(mism)
        for m in mism:
            dm, dl, dh = _band(f[m] - f["possibilistic"])
            b_ok = b_ok and dl > 0
            parts.append(f"{m} {dm / 1e3:+.2f} [{dl / 1e3:+.2f}, {dh / 1e3:+.2f}]")
        held["A"] += a_ok
        held["B"] += b_ok
        sig = " (significant)" if significant(lo, hi) else ""
        out.append(
            f"| {data.labels[p] or 'the only point'} | {mean / 1e3:+.2f} "
            f"[{lo / 1e3:+.2f}, {hi / 1e3:+.2f}]{sig} | {'holds' if a_ok else 'fails'} | "
            + ("; ".join(parts) or "none mismatched")
            + f" | {'holds' if b_ok else 'fails'} |"
        )
    n = len(data.points)
    out.append(f"\nA holds at {held['A']} of {n} points, B at {held['B']} of {n}.\n")
    return out


def figure_inputs(data: SweepData) -> tuple[Any, Any, Any, Any, Any, Any]:
    """What :func:`possearch.report.plotting_studies.sweep_figures` draws, as plain arrays."""
    n = len(data.points)
    final = {m: np.array([_band(data.final[p][m]) for p in range(n)]) for m in data.methods}
    reg = {m: np.array([regret(data, p, m) for p in range(n)]) for m in data.methods}
    winners = [data.best(p) for p in range(n)]
    return data.axes, data.levels, data.methods, final, reg, winners


def write_sweep_outputs(out: Path, figures: bool = True, checked: bool = False) -> list[str]:
    """Write sweep.csv, regret.csv, report.md and the figures of the sweep in ``out``
    (``checked``: as for :func:`possearch.report.tables.write_outputs`)."""
    with own_directory(out):
        store, _ = open_store(out, check=not checked)
        try:
            data = load_sweep(out, store)
            ctx = StudyOutput(out, data, figures)
            written: list[str] = []
            for w in writers("sweep"):  # by stage: the tables, what packages add, the figures
                written += w.write(ctx)
            return written
        finally:
            store.close()


# -- the sweep's files as writers (possearch.writers: stage 0 the tables and the report, 2 the
# figures) ---------------------------------------------------------------------------------------
def _sweep_table(name: str, write: Any) -> Any:
    def run(ctx: StudyOutput) -> list[str]:
        write(ctx.data, ctx.out / name)
        return [name]

    return run


def _sweep_figures(ctx: StudyOutput) -> list[str]:
    if not (ctx.figures and all(len(d.runs) for d in ctx.data.points)):
        return []
    if not plotting.available():
        return ["(figures skipped: pip install 'possearch[plot]')"]
    return plotting_studies.sweep_figures(*figure_inputs(ctx.data), ctx.out)


register_writer("sweep", "sweep_csv", _sweep_table("sweep.csv", write_sweep_csv),
                "each point's final mean OSPA, POS and counts per method", stage=0)  # fmt: skip
register_writer("sweep", "regret_csv", _sweep_table("regret.csv", write_regret_csv),
                "each method's regret at each point", stage=0)  # fmt: skip
register_writer("sweep", "report", _sweep_table("report.md", write_sweep_report), "the report",
                stage=0)  # fmt: skip
register_writer("sweep", "figures", _sweep_figures, "the sweep's figures", stage=2)
