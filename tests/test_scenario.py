import copy

import numpy as np
import pytest

from possearch.config.presets import PRESETS, preset_dict
from possearch.config.scenario import from_dict, load_preset, loads_toml, replace
from possearch.errors import ConfigError
from possearch.world.build import curve, world


def test_paper_preset_matches_spec_table():
    sc = load_preset("paper")
    g = world(sc).grid
    assert (g.nx, g.ny, g.cell_m, g.n_cells) == (100, 90, 1000.0, 9000)
    assert sc.targets.count == 80 and sc.targets.corner_m == 25_000.0
    assert sc.sensor.false_alarm == 0.005
    assert (sc.sensor.pd_true.mu_m, sc.sensor.pd_true.sigma_m) == (3500.0, 920.0)
    assert len(world(sc).actions) == 18
    assert sc.drone.turn_rates_deg_s[3] == -0.1  # the paper's "-1" typo fixed
    assert (sc.search.zeta, sc.search.tau, sc.search.max_steps) == (0.8, 0.8, 220)
    assert (sc.ospa.cutoff_m, sc.ospa.order) == (50_000.0, 1.0)
    # true Pd < 1e-4 at max_range (SPEC §7)
    assert curve(sc.sensor.pd_true)(np.array([10_000.0]))[0] < 1e-4
    low = load_preset("paper-lowfa")
    assert low.sensor.false_alarm == 0.001
    assert replace(low, sensor=sc.sensor, name="paper", description=sc.description) == sc


@pytest.mark.parametrize("name", list(PRESETS))
def test_toml_round_trip(name):
    sc = load_preset(name)
    text = sc.to_toml()
    again = loads_toml(text)
    assert again == sc
    assert again.to_toml() == text


def test_preset_plus_overrides():
    sc = loads_toml('preset = "paper"\n[sensor]\nfalse_alarm = 0.001\n')
    assert sc.sensor.false_alarm == 0.001
    assert sc.area == load_preset("paper").area


def _bad(mutate, match):
    d = preset_dict("paper")
    mutate(d)
    with pytest.raises(ConfigError, match=match):
        from_dict(d)


def test_unknown_key_suggests_the_nearest():
    _bad(
        lambda d: d["sensor"].update(false_alarms=0.1),
        r"sensor\.false_alarms: unknown key; "
        r"did you mean 'false_alarm'\?",
    )
    _bad(lambda d: d.update(aera={}), r"aera: unknown key; did you mean 'area'\?")


@pytest.mark.parametrize(
    "mutate,match",
    [
        (
            lambda d: d["sensor"].update(false_alarm=1.5),
            r"sensor\.false_alarm: probability outside \[0, 1\] "
            r"\(got 1\.5; expected 0 <= value <= 1\)",
        ),
        (lambda d: d["sensor"].update(false_alarm=-0.1), r"sensor\.false_alarm: probability"),
        (lambda d: d["sensor"].update(false_alarm="0.1"), r"sensor\.false_alarm: wrong type"),
        (lambda d: d["targets"].update(count=True), r"targets\.count: wrong type"),
        (lambda d: d["targets"].update(count=2.5), r"targets\.count: wrong type"),
        (lambda d: d["area"].update(width_m=0.0), r"area\.width_m: out of range"),
        (lambda d: d["area"].update(width_m=float("nan")), r"area\.width_m: not finite"),
        (lambda d: d["area"].update(width_m=100_500.0), r"area\.width_m: not a whole number"),
        (lambda d: d["sensor"].update(max_range_m=600.0), r"sensor\.max_range_m: too short"),
        (lambda d: d["sensor"].update(max_range_m=-5.0), r"sensor\.max_range_m: out of range"),
        (lambda d: d["drone"].update(start_x_m=-1.0), r"drone\.start_x_m: start outside"),
        (
            lambda d: d["drone"].update(start_heading_deg=-90.0),
            r"drone\.start_heading_deg: no admissible first action",
        ),
        (lambda d: d["drone"].update(turn_rates_deg_s=[]), r"drone\.turn_rates_deg_s: empty"),
        (lambda d: d["drone"].update(durations_s=[60.0, -1.0]), r"drone\.durations_s\[1\]"),
        (
            lambda d: d["sensor"]["pd_true"].update(mu_m=9000.0),
            r"sensor\.pd_true: true curve leaves the band .* at [0-9.]+ m",
        ),
        (
            lambda d: d["sensor"].update(false_alarm_lo=0.01, false_alarm_hi=0.001),
            r"sensor\.false_alarm_lo: above false_alarm_hi",
        ),
        (
            lambda d: d["sensor"].update(false_alarm_lo=0.01, false_alarm_hi=0.02),
            r"sensor\.false_alarm: true F outside",
        ),
        (
            lambda d: d["sensor"].update(detection_model="combind"),
            r"sensor\.detection_model: not an allowed value; did you mean 'combined'\?",
        ),
        (lambda d: d["targets"].update(count=2000), r"targets\.count: too many targets"),
        (lambda d: d["targets"].update(corner_m=60_000.0), r"targets\.corner_m: corner squares"),
        (lambda d: d["targets"].update(corner_m=2_500.5), r"targets\.corner_m: not a whole"),
        (lambda d: d["sensor"]["pd_a"].pop("sigma_m"), r"sensor\.pd_a\.sigma_m: missing"),
        (lambda d: d["sensor"]["pd_b"].update(sigma_m=0.0), r"sensor\.pd_b\.sigma_m: out of range"),
        (lambda d: d["search"].update(tau=2.0), r"search\.tau: probability outside"),
        (lambda d: d.pop("ospa"), r"ospa: missing"),
        (lambda d: d["area"].update(cell_size_m=1.0), r"area\.cell_size_m: too many cells"),
        (lambda d: d.update(area=5), r"area: wrong type"),
    ],
)
def test_bad_values_name_key_and_value(mutate, match):
    _bad(mutate, match)


def test_table_curves():
    d = preset_dict("paper")
    d["sensor"]["pd_true"] = {
        "kind": "table",
        "range_m": [0.0, 3000.0, 6000.0, 10000.0],
        "pd": [0.98, 0.6, 0.05, 0.0],
    }
    d["sensor"]["pd_a"] = {
        "kind": "table",
        "range_m": [0.0, 3000.0, 6000.0, 10000.0],
        "pd": [0.9, 0.5, 0.0, 0.0],
    }
    sc = from_dict(copy.deepcopy(d))
    assert curve(sc.sensor.pd_true)(np.array([1500.0]))[0] == pytest.approx(0.79)
    d["sensor"]["pd_a"]["pd"] = [0.9, 0.95, 0.0, 0.0]
    with pytest.raises(ConfigError, match=r"sensor\.pd_a\.pd: Pd increases with range"):
        from_dict(copy.deepcopy(d))
    d["sensor"]["pd_a"]["pd"] = [0.9, 0.5]
    with pytest.raises(ConfigError, match=r"sensor\.pd_a\.pd: a table needs"):
        from_dict(d)


def test_warns_when_true_curve_is_cut_by_max_range():
    d = preset_dict("paper")
    d["sensor"]["max_range_m"] = 5000.0
    # true Pd at 5 km: 1 - Phi((5000 - 3500) / 920) = 1 - Phi(1.630) = 0.0515 > 0.01
    with pytest.warns(UserWarning, match=r"sensor\.pd_true\) is 0\.0515 at max_range_m = 5000"):
        from_dict(d)


def test_bad_toml_syntax_is_a_config_error():
    with pytest.raises(ConfigError, match="not valid TOML"):
        loads_toml("[area\nwidth_m = 3")


def test_unknown_preset():
    with pytest.raises(ConfigError, match=r"preset: unknown preset; did you mean 'paper'\?"):
        loads_toml('preset = "papr"')


def test_unknown_method_in_tau_by_method_is_refused_before_any_mission():
    from possearch.methods import check_tau_keys

    d = preset_dict("paper")
    d["search"]["tau_by_method"] = {"bayes-tru": 0.9}
    sc = from_dict(d)
    with pytest.raises(
        ConfigError,
        match=r"search\.tau_by_method\.bayes-tru: unknown belief "
        r"model; did you mean 'bayes-true'\?",
    ):
        check_tau_keys(sc)


@pytest.mark.parametrize("sets", [
    [], ["drone.starts=[[1000.0, 0.0, 90.0], [2000.0, 0.0, 90.0]]"],
    ["search.tau_by_method={bayes-mid = 0.7}", "fleet.min_separation_m=10.0"],
    ["sensor.band_position=0.3", "sensor.max_range_m=16000.0", "sensor.false_alarm_hi=0.01"],
    ["description='x = \"y\"'", "plan.altitude_m=50.0", "area.origin_lon=10.0",
     "area.origin_lat=45.0"],
])  # fmt: skip
def test_to_toml_is_tomli_w_of_the_dict(sets):
    """Scenario.to_toml assembles cached sections: the same text as dumping the whole dict
    (a sweep store's identity hashes it), and it loads back to the same scenario."""
    import tomli_w

    from possearch.config.load import load_config, loads_toml

    sc = load_config("paper", None, sets)
    assert sc.to_toml() == tomli_w.dumps(sc.to_dict())
    assert sc.to_toml() == sc.to_toml()  # the cached path
    assert loads_toml(sc.to_toml(), "t") == sc
