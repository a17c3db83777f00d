"""An experiment's drift section (SPEC §12.6): the fraction of the objects detected against
time with 95 % bands, the median time to first detection, and the POS each belief predicted
against the fraction realised. Reads the experiment's arrays alone.

``detected.csv`` has, per step k: the step's mean elapsed time (h) and, per method m, the
fraction of all objects of the paired runs detected by k (``m.detected``) with its exact
95 % binomial band (Clopper-Pearson: ``m.detected.lo``, ``m.detected.hi``) and the mean POS
the method's belief predicted (``m.predicted``: over its own initial ensemble, SPEC §12.6).
The figure ``fig6_detected.png`` draws them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from possearch.files import atomic_write_text
from possearch.report.accounting import first_detections, quartiles
from possearch.writers import StudyOutput, register_writer


def clopper_pearson(k: NDArray[np.float64], n: int, level: float = 0.95):
    """The exact binomial interval of ``k`` successes in ``n`` trials (arrays of k)."""
    from scipy.stats import beta  # 0.4 s to import: only a drift report pays it

    a = (1.0 - level) / 2.0
    k = np.asarray(k, dtype=np.float64)
    lo = np.where(k > 0, beta.ppf(a, k, n - k + 1), 0.0)
    hi = np.where(k < n, beta.ppf(1 - a, k + 1, n - k), 1.0)
    return lo, hi


def curves(data: Any, method: str) -> dict[str, NDArray[np.float64]]:
    """Per step: objects detected by then over all paired runs, its band, the predicted POS."""
    v = data.metric[method]
    counts = {r["run"]: r["targets"].shape[0] for r in data.run_rows if r["method"] == method}
    n = int(sum(counts[r] for r in data.runs))
    det = v["targets_detected"].sum(axis=0)
    lo, hi = clopper_pearson(det, max(n, 1))
    return {
        "objects": np.array(n),
        "detected": det / max(n, 1),
        "lo": lo,
        "hi": hi,
        "predicted": v["pos"].mean(axis=0),
        "hours": v["elapsed_s"].mean(axis=0) / 3600.0,
    }


def write_detected(data: Any, path: Path) -> None:
    header = ["k", "hours"] + [
        f"{m}.{s}"
        for m in data.methods
        for s in ("detected", "detected.lo", "detected.hi", "predicted")
    ]
    cols = [curves(data, m) for m in data.methods]
    hours = cols[0]["hours"] if cols else np.zeros(0)
    lines = [",".join(header)]
    for j, k in enumerate(data.k):
        row = [str(k), f"{hours[j]:.6f}"]
        for c in cols:
            row += [f"{c[s][j]:.6f}" for s in ("detected", "lo", "hi", "predicted")]
        lines.append(",".join(row))
    atomic_write_text(path, "\n".join(lines) + "\n")


def section(data: Any, ks: list[int]) -> list[str]:
    """The report's drift section (see the module's docstring)."""
    out = ["## Objects that drift (SPEC §12.6)\n"]
    out.append(
        "Fraction detected: the objects of all paired runs with at least one true report by "
        "step k, with the exact 95 % binomial band (Clopper-Pearson). Predicted: the mean POS "
        "the method's belief predicted for its own path over its initial ensemble (a belief "
        "whose model is right predicts the fraction it realises; bayes-static predicts "
        "for an object that does not move). Time to first detection: quartiles over the "
        "objects, those never detected counted as after the mission.\n"
    )
    out.append("| k | hours | method | detected | 95 % band | predicted POS |")
    out.append("|---|---|---|---|---|---|")
    for k in ks:
        for m in data.methods:
            c = curves(data, m)
            j = k - 1
            out.append(
                f"| {k} | {c['hours'][j]:.2f} | {m} | {c['detected'][j]:.3f} | "
                f"[{c['lo'][j]:.3f}, {c['hi'][j]:.3f}] | {c['predicted'][j]:.3f} |"
            )
    out.append("")
    out.extend(by_time(data))
    out.append("| method | objects | detected by the end | first detection (h): q1 | median "
               "| q3 |")  # fmt: skip
    out.append("|---|---|---|---|---|---|")
    for m in data.methods:
        steps, times = first_detections(data, m)
        hours = np.where(steps > 0, times / 3600.0, np.inf)
        q1, med, q3 = quartiles(hours)
        out.append(f"| {m} | {steps.size} | {int(np.count_nonzero(steps))} | {_h(q1)} | "
                   f"{_h(med)} | {_h(q3)} |")  # fmt: skip
    out.append("")
    return out


def by_time(data: Any) -> list[str]:
    """The fraction detected by whole hours of flight (methods fly different times per step:
    compare them at equal times), from each object's first detection time; "-" past the end
    of a method's shortest run."""
    ends = {m: float(np.min(data.metric[m]["elapsed_s"][:, -1])) for m in data.methods}
    last = int(max(ends.values()) // 3600.0)
    hours = list(range(1, last + 1))
    if not hours:
        return []
    out = ["Fraction of the objects detected by time (h since the search started), exact "
           "95 % band:\n"]  # fmt: skip
    out.append("| method | " + " | ".join(f"{h} h" for h in hours) + " |")
    out.append("|---|" + "---|" * len(hours))
    for m in data.methods:
        steps, times = first_detections(data, m)
        n = steps.size
        cells = []
        for h in hours:
            if h * 3600.0 > ends[m] + 1e-9:
                cells.append("-")
                continue
            k = int(np.count_nonzero((steps > 0) & (times <= h * 3600.0)))
            lo, hi = clopper_pearson(np.array([k]), max(n, 1))
            cells.append(f"{k / max(n, 1):.2f} [{lo[0]:.2f}, {hi[0]:.2f}]")
        out.append(f"| {m} | " + " | ".join(cells) + " |")
    out.append("")
    return out


def _h(v: float) -> str:
    if np.isnan(v):
        return "-"
    return "never" if np.isinf(v) else f"{v:.2f}"


def draw(data: Any, path: Path) -> None:
    """``fig6_detected.png``: fraction detected against time, bands, predicted POS dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for i, m in enumerate(data.methods):
        c = curves(data, m)
        colour = f"C{i}"
        ax.plot(c["hours"], c["detected"], color=colour, lw=1.8, label=f"{m} (realised)")
        ax.fill_between(c["hours"], c["lo"], c["hi"], color=colour, alpha=0.15, lw=0)
        ax.plot(c["hours"], c["predicted"], color=colour, lw=1.0, ls="--")
    ax.set_xlabel("time since the search started (h)")
    ax.set_ylabel("fraction of objects detected")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.set_title(f"{data.scenario.name}: realised (95 % band) and predicted POS (dashed)")
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _write(ctx: StudyOutput) -> list[str]:
    data = ctx.data
    if getattr(data.scenario, "drift", None) is None or not data.runs:
        return []
    write_detected(data, ctx.out / "detected.csv")
    written = ["detected.csv"]
    if not ctx.figures:
        return written
    try:
        import matplotlib  # noqa: F401 - the optional [plot] extra
    except ImportError:
        return written
    draw(data, ctx.out / "fig6_detected.png")
    return written + ["fig6_detected.png"]


register_writer(
    "experiment", "drift", _write, "detected.csv and fig6_detected.png (objects that drift)"
)


def sweep_section(data: Any) -> list[str]:
    """A sweep's drift table: at every point, each method's fraction of the objects detected
    by the end (exact 95 % band), the median time to first detection and the predicted POS
    (highest fraction in bold)."""
    out = ["## Objects that drift at each point (SPEC §12.6)\n"]
    out.append("Fraction of the objects detected by the last step [exact 95 % band]; median "
               "time to first detection (h; never: fewer than half were found); the mean POS "
               "the belief predicted.\n")  # fmt: skip
    out.append("| point | " + " | ".join(data.methods) + " |")
    out.append("|---|" + "---|" * len(data.methods))
    for p, d in enumerate(data.points):
        texts, fractions = [], []
        for m in data.methods:
            c = curves(d, m)
            steps, times = first_detections(d, m)
            _, med, _ = quartiles(np.where(steps > 0, times / 3600.0, np.inf))
            fractions.append(float(c["detected"][-1]))
            when = _h(med) + ("" if _h(med) in ("never", "-") else " h")
            texts.append(f"{c['detected'][-1]:.2f} [{c['lo'][-1]:.2f}, {c['hi'][-1]:.2f}], "
                         f"median {when}, predicted {c['predicted'][-1]:.2f}")  # fmt: skip
        best = int(np.argmax(fractions))
        cells = [f"**{t}**" if i == best else t for i, t in enumerate(texts)]
        out.append(f"| {data.labels[p] or 'the only point'} | " + " | ".join(cells) + " |")
    out.append("")
    out.extend(sweep_regrets(data))
    return out


def detected_by_end(d: Any, m: str) -> NDArray[np.float64]:
    """Per paired run: the fraction of its objects detected by the last step."""
    counts = {r["run"]: r["targets"].shape[0] for r in d.run_rows if r["method"] == m}
    n = np.array([max(1, counts[r]) for r in d.runs], dtype=np.float64)
    return d.metric[m]["targets_detected"][:, -1] / n


def sweep_regrets(data: Any) -> list[str]:
    """Each method's worst point (the lowest fraction detected by the end: the minimax
    method has the highest) and its regret at each point, the best method's fraction there
    minus its own, paired over runs with a 95 % t-band (SPEC §10.4)."""
    from possearch.stats import mean_band

    n_points = len(data.points)
    frac = [{m: detected_by_end(d, m) for m in data.methods} for d in data.points]
    out = ["Regret: the best method's fraction detected by the end at that point minus the "
           "method's (paired over runs, 95 % band); worst case: the method's lowest fraction "
           "over the points.\n"]  # fmt: skip
    out.append("| method | worst case | at | " + " | ".join(
        data.labels[p] or "the only point" for p in range(n_points)) + " |")  # fmt: skip
    out.append("|---|---|---|" + "---|" * n_points)
    worst: dict[str, float] = {}
    for m in data.methods:
        means = [float(frac[p][m].mean()) for p in range(n_points)]
        at = int(np.argmin(means))
        worst[m] = means[at]
        cells = []
        for p in range(n_points):
            best = max(data.methods, key=lambda k: float(frac[p][k].mean()))
            mean, lo, hi = mean_band((frac[p][best] - frac[p][m])[:, None])
            cells.append(f"{mean[0]:+.2f} [{lo[0]:+.2f}, {hi[0]:+.2f}]")
        out.append(f"| {m} | {worst[m]:.2f} | {data.labels[at] or 'the only point'} | "
                   + " | ".join(cells) + " |")  # fmt: skip
    minimax = max(data.methods, key=lambda m: worst[m])
    out.append(f"\n**Minimax method** (the highest worst-case fraction detected): **{minimax}** "
               f"({worst[minimax]:.2f}).\n")  # fmt: skip
    return out
