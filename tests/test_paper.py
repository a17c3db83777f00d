"""End to end on the paper preset: 220 steps of each method through the CLI (slow)."""

import csv
import json

import pytest

from possearch.config.scenario import load_preset
from possearch.world.build import world
from tests.helpers import cli


@pytest.mark.slow
@pytest.mark.parametrize(
    "method", ["possibilistic", "bayes-true", "bayes-mid", "bayes-lo", "bayes-hi"]
)
def test_paper_preset_220_steps(tmp_path, method):
    out = tmp_path / method
    r = cli("run", "--preset", "paper", "--method", method, "--seed", "1", "--out", str(out))
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader((out / "steps.csv").read_text().splitlines()))
    assert len(rows) == 220
    sc = load_preset("paper")
    g = world(sc).grid
    leg = sc.drone.speed_mps * max(sc.drone.durations_s)
    for row in rows:
        # SPEC §5: with no admissible action the drone flies the action ending nearest the
        # centre, which can leave S for a step or two near an edge; never more than a leg
        x, y = float(row["x_m"]), float(row["y_m"])
        assert -leg <= x <= g.width_m + leg and -leg <= y <= g.height_m + leg
        assert 0.0 <= float(row["ospa_m"]) <= 50_000.0
        assert int(row["true_positives"]) + int(row["false_positives"]) == int(row["n_estimates"])
        assert int(row["targets_detected"]) <= 80
        assert int(row["impossible"]) == 0
    info = [float(r["information"]) for r in rows]
    assert all(0.0 <= v <= 1.0 for v in info)
    assert info[-1] < info[0]  # the search reduces uncertainty
    # time advances by each action's duration
    t = [float(r["time_s"]) for r in rows]
    d = [float(r["duration_s"]) for r in rows]
    assert abs(t[-1] - sum(d)) < 1e-6
    s = json.loads((out / "summary.json").read_text())
    assert s["final"]["k"] == 220 and s["config"]["name"] == "paper"
    for fig in ("scenario.png", "pd.png", "maps.png"):
        assert (out / fig).stat().st_size > 10_000
