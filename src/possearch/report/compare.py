"""Several experiments side by side at equal elapsed time (fleets of different sizes).

``possearch compare DIR1 DIR2 ... --out OUT`` reads each experiment database and writes
``compare.csv`` (mean OSPA and 95 % band of every (experiment, method) against the fleet's
elapsed time), ``compare.md`` (the same at a few times, and each curve's configuration) and
``compare_ospa_time.png``. The time axis ends at the shortest run of all, so every run
counts at every point. Runs are paired within an experiment, not across experiments: bands
are per curve.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from possearch.errors import ExperimentError
from possearch.files import atomic_write_text, refuse_overwrite, same_file, starts_with
from possearch.report import plotting
from possearch.report.tables import load, time_curves
from possearch.stats import mean_band, paired_band

#: hours at which compare.md tabulates the curves (those within the common time axis)
REPORT_HOURS = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0)


#: the outputs of :func:`compare`, and how each begins when possearch wrote it
OUTPUTS = {"compare.csv": b"time_s,", "compare.md": b"# Mean OSPA against elapsed time\n"}


def compare(
    dirs: list[Path], labels: list[str], out: Path, figures: bool = True, force: bool = False
) -> list[str]:
    if len(labels) != len(dirs):
        raise ExperimentError(f"{len(labels)} labels for {len(dirs)} experiments")
    for d in dirs:
        if same_file(out, d):
            raise ExperimentError(
                f"{out}: is one of the experiments compared; choose another --out"
            )
    for name, mark in OUTPUTS.items():
        refuse_overwrite(out / name, starts_with(mark, len(mark)), force)
    ours = (out / "compare.md").is_file() and starts_with(OUTPUTS["compare.md"])(out / "compare.md")
    refuse_overwrite(out / "compare_ospa_time.png", lambda _: ours, force)
    datas = [load(d) for d in dirs]
    try:
        cutoffs = {d.scenario.ospa.cutoff_m for d in datas}
        if len(cutoffs) != 1:
            raise ExperimentError("the experiments use different OSPA cut-offs: not comparable")
        empty = [str(d) for d, data in zip(dirs, datas, strict=True) if not data.runs]
        if empty:
            raise ExperimentError(f"{empty[0]}: no run is complete for every method yet")
        end = min(float(data.metric[m]["elapsed_s"][:, -1].min()) for data in datas
                  for m in data.methods)  # fmt: skip
        curves: dict[str, tuple] = {}
        raw: dict[str, tuple[str, list[int], str, np.ndarray]] = {}
        info: dict[str, str] = {}
        seconds = np.array([])
        for label, data in zip(labels, datas, strict=True):
            seconds, per_run = time_curves(data, end)
            for m, values in per_run.items():
                name = f"{label}: {m}"
                curves[name] = mean_band(values)
                raw[name] = (m, data.runs, data.meta["seed"], values)
                sc = data.scenario
                info[name] = (
                    f"{sc.drone.n_drones} drone(s), {sc.fleet.coordination}, {len(data.runs)} runs"
                )
        out.mkdir(parents=True, exist_ok=True)
        _write_csv(out / "compare.csv", seconds, curves)
        md = _md(seconds, curves, info, labels, dirs) + _paired(seconds, raw, labels[0])
        atomic_write_text(out / "compare.md", md)
        written = ["compare.csv", "compare.md"]
        if figures and plotting.available():
            plotting.compare_figure(
                seconds, curves, cutoffs.pop(), "mean OSPA against elapsed time, 95 % bands",
                out / "compare_ospa_time.png",
            )  # fmt: skip
            written.append("compare_ospa_time.png")
        return written
    finally:
        for data in datas:
            data.store.close()


def _write_csv(path: Path, seconds: np.ndarray, curves: dict[str, tuple]) -> None:
    header = ["time_s"] + [f"{n}{s}" for n in curves for s in ("", " lo", " hi")]
    lines = [",".join(f'"{h}"' if "," in h or ":" in h else h for h in header)]
    for j, t in enumerate(seconds):
        row = [f"{t:.1f}"] + [f"{b[i][j]:.3f}" for b in curves.values() for i in range(3)]
        lines.append(",".join(row))
    atomic_write_text(path, "\n".join(lines) + "\n")


def _md(seconds, curves, info, labels, dirs) -> str:
    hours = [h for h in REPORT_HOURS if h * 3600.0 <= seconds[-1] + 1e-9]
    last = seconds[-1] / 3600.0
    if not hours or not math.isclose(hours[-1], last):
        hours.append(last)
    at = [int(np.argmin(np.abs(seconds - h * 3600.0))) for h in hours]
    lines = [
        "# Mean OSPA against elapsed time\n",
        "Experiments: "
        + "; ".join(f"`{lab}` = {d}" for lab, d in zip(labels, dirs, strict=True))
        + ". A step's result counts from the moment the last drone of the fleet finishes it; "
        "bands are 95 % t-intervals over the runs of each experiment.\n",
        "| curve | fleet | " + " | ".join(f"{h:.3g} h" for h in hours) + " |",
        "|---|---|" + "---|" * len(hours),
    ]
    for name, (mean, lo, hi) in curves.items():
        cells = [f"{mean[j] / 1e3:.1f} [{lo[j] / 1e3:.1f}, {hi[j] / 1e3:.1f}]" for j in at]
        lines.append(f"| {name} | {info[name]} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _paired(seconds: np.ndarray, raw: dict, first: str) -> str:
    """Differences to the first experiment's curve of the same method, paired over runs.

    Run i of seed S has the same targets in every experiment (SPEC §7.1), so when two
    experiments share the seed the difference is paired on targets, like the differences
    between methods within an experiment.
    """
    hours = [h for h in REPORT_HOURS if h * 3600.0 <= seconds[-1] + 1e-9] or [seconds[-1] / 3600]
    at = [int(np.argmin(np.abs(seconds - h * 3600.0))) for h in hours]
    lines = [
        "",
        f"## Differences to `{first}`, paired over runs (same seed: same targets in run i)\n",
        "| curve minus reference | " + " | ".join(f"{h:.3g} h" for h in hours) + " |",
        "|---|" + "---|" * len(hours),
    ]
    refs = {m: v for name, v in raw.items() if name.startswith(f"{first}: ") for m in [v[0]]}
    for name, (m, runs, seed, values) in raw.items():
        ref = refs.get(m)
        if ref is None or name.startswith(f"{first}: ") or ref[2] != seed:
            continue
        common = sorted(set(runs) & set(ref[1]))
        a = values[[runs.index(r) for r in common]]
        b = ref[3][[ref[1].index(r) for r in common]]
        mean, lo, hi = paired_band(a, b)
        cells = [f"{mean[j] / 1e3:+.1f} [{lo[j] / 1e3:+.1f}, {hi[j] / 1e3:+.1f}]" for j in at]
        lines.append(f"| {name} - {first}: {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
