"""Named scenarios. Every number of a preset lives here, once (SPEC §7).

``paper`` is the scenario of Chen, Ristic & Kim (2024); the values the paper does not
publish are the documented assumptions of SPEC §7 (marked ``# assumption`` below).
"""

from __future__ import annotations

import copy
import difflib
from typing import Any

from possearch.errors import ConfigError

PAPER: dict[str, Any] = {
    "name": "paper",
    "description": "Chen, Ristic & Kim (Entropy 2024) Sec. 5 scenario; SPEC §7",
    "area": {
        "width_m": 100_000.0,  # paper: 100 km x 90 km
        "height_m": 90_000.0,
        "cell_size_m": 1_000.0,  # paper: 1 km cells, n_c = 9000
    },
    "targets": {
        "count": 80,  # paper
        "placement": "corners",  # paper: NW and SE corner regions
        "corner_m": 25_000.0,  # assumption (SPEC §7): 25 km corner squares
    },
    "sensor": {
        "max_range_m": 10_000.0,  # assumption: instrumented range, true Pd < 1e-4 there
        "false_alarm": 0.005,  # paper: F = 0.005, known precisely
        "sigma_range_m": 100.0,  # paper
        "sigma_bearing_deg": 1.0,  # paper
        "altitude_m": 0.0,  # assumption: horizontal range
        "detection_model": "combined",  # assumption (SPEC §2.4)
        "pd_true": {"kind": "gaussian", "mu_m": 3_500.0, "sigma_m": 920.0},  # assumption
        "pd_a": {"kind": "gaussian", "mu_m": 3_000.0, "sigma_m": 800.0},  # assumption
        "pd_b": {"kind": "gaussian", "mu_m": 8_000.0, "sigma_m": 2_000.0},  # assumption
    },
    "drone": {
        "speed_mps": 30.0,  # assumption
        "start_x_m": 50_000.0,  # assumption: centre of the south edge
        "start_y_m": 0.0,
        "start_heading_deg": 90.0,  # assumption: heading north
        "turn_rates_deg_s": [-0.4, -0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3, 0.4],  # paper
        "durations_s": [60.0, 120.0],  # paper
        "scan_interval_s": 0.0,  # assumption: one scan at the end of each action
        "start_jitter_m": 0.0,
        "start_jitter_deg": 0.0,
    },
    "search": {
        "zeta": 0.8,  # paper
        "tau": 0.8,  # assumption (SPEC §6): tau = zeta
        "max_steps": 220,  # paper
        "stop_epsilon": 0.0,  # Monte Carlo: stopping rule off
        "bayes_reward": "exact",  # SPEC §3 default
        "tie_tolerance": 1e-9,  # SPEC §5
    },
    "ospa": {"cutoff_m": 50_000.0, "order": 1.0},  # paper: c = 50 km, p = 1
}

PAPER_LOWFA: dict[str, Any] = copy.deepcopy(PAPER)
PAPER_LOWFA["name"] = "paper-lowfa"
PAPER_LOWFA["description"] = "the paper scenario with F = 0.001 (SPEC §7, our study)"
PAPER_LOWFA["sensor"]["false_alarm"] = 0.001

#: a person in the water (issue 35, SPEC §12): the paper's drone and area, its sensor scaled
#: to a quarter of the range (a person in the water is small), one object drifting with the
#: current and a PIW-1 leeway
DRIFT_PIW: dict[str, Any] = copy.deepcopy(PAPER)
DRIFT_PIW["name"] = "drift-piw"
DRIFT_PIW["description"] = (
    "one person in the water, last seen 30 km north of the drone 3 h before the search; "
    "wind 8 m/s from the west, current (0.25, 0.10) m/s; the paper's sensor at a quarter of "
    "its range (SPEC §12, issue 35)"
)
DRIFT_PIW["targets"] = {"count": 1, "placement": "uniform"}  # placement unused: the drift
DRIFT_PIW["sensor"].update(
    {
        "max_range_m": 2_500.0,  # a quarter of the paper's 10 km
        "sigma_range_m": 25.0,  # a quarter of the paper's 100 m
        "pd_true": {"kind": "gaussian", "mu_m": 875.0, "sigma_m": 230.0},
        "pd_a": {"kind": "gaussian", "mu_m": 750.0, "sigma_m": 200.0},
        "pd_b": {"kind": "gaussian", "mu_m": 2_000.0, "sigma_m": 500.0},
    }
)
DRIFT_PIW["search"]["max_steps"] = 200
DRIFT_PIW["drift"] = {
    "category": "piw",  # OpenDrift OBJECTPROP PIW-1 (Allen & Plourde 1999)
    "lkp_x_m": 50_000.0,  # 30 km north of the drone's start (50 km, 0 km)
    "lkp_y_m": 30_000.0,
    "lkp_sd_m": 3_000.0,
    "lkp_time_s": -3 * 3600.0,  # 3 h before the search starts
    "wind_ms": 8.0,
    "wind_to_deg": 90.0,  # from the west: blowing towards the east
    "current_ms": [0.25, 0.10],
    "current_sd_ms": 0.08,
    "particles": 5_000,
}

PRESETS: dict[str, dict[str, Any]] = {
    "paper": PAPER,
    "paper-lowfa": PAPER_LOWFA,
    "drift-piw": DRIFT_PIW,
}


#: built-in sweeps (``possearch sweep --preset NAME``), in the grid-file format of
#: :mod:`possearch.experiment.sweep`
ROBUSTNESS: dict[str, Any] = {
    "description": "the paper's robustness claim across the band (issue 12): 5 band "
    "positions x 2 band families x 2 false-alarm rates x 7 methods, start jitter on",
    "preset": "paper",
    "methods": [
        "possibilistic",
        "possibilistic-profile",
        "possibilistic-shared",
        "bayes-true",
        "bayes-mid",
        "bayes-lo",
        "bayes-hi",
    ],
    "runs": 100,
    # our choice: 5 km and 30 degrees average over path geometry (the verdict moves with the
    # start pose, README "What the paper reproduction shows")
    # max_range_m: the paper's rule (SPEC §7: the range where the true Pd is below 1e-4)
    # applied to the whole band, since the true curve moves up to the upper curve here
    # (8 km, 2 km), which is still 0.16 at the preset's 10 km; at 16 km it is 3e-5
    "set": {
        "drone.start_jitter_m": 5_000.0,
        "drone.start_jitter_deg": 30.0,
        "sensor.max_range_m": 16_000.0,
    },
    "axes": {
        "sensor.band_position": [0.0, 0.25, 0.5, 0.75, 1.0],
        "sensor.band_family": ["mixture", "parameters"],
        "sensor.false_alarm": [0.001, 0.005],
    },
}

SWEEPS: dict[str, dict[str, Any]] = {"robustness": ROBUSTNESS}


def sweep_dict(name: str) -> dict[str, Any]:
    """A deep copy of a built-in sweep's plain data."""
    return copy.deepcopy(SWEEPS[name])


def preset_names() -> list[str]:
    return list(PRESETS)


def preset_dict(name: str) -> dict[str, Any]:
    """A deep copy of the preset's plain data."""
    if name not in PRESETS:
        close = difflib.get_close_matches(name, PRESETS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError("preset", "unknown preset" + hint, name, "one of " + ", ".join(PRESETS))
    return copy.deepcopy(PRESETS[name])
