"""The mission as a Gymnasium environment and a PettingZoo parallel one (issue 23)."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

from possearch.config.scenario import from_dict
from possearch.errors import ConfigError
from possearch.mission import fly
from possearch.records import STEP_COLUMNS
from possearch.rl import SearchEnv, SearchParallelEnv
from tests.conftest import small_dict


def _d(**over):
    d = small_dict()
    for section, values in over.items():
        d.setdefault(section, {}).update(values)
    return d


@pytest.mark.parametrize("method", ["possibilistic", "bayes-mid"])
def test_gymnasium_check_env_passes(method):
    env = gymnasium.make("possearch/Search-v0", config=_d(search={"max_steps": 8}),
                         method=method, render_mode="rgb_array")  # fmt: skip
    check_env(env.unwrapped)
    env.reset(seed=1)  # and through gymnasium's own wrappers (order, passive checker)
    for _ in range(3):
        env.step(env.action_space.sample())
    img = env.render()
    assert img.shape == (18, 20, 3) and img.dtype == np.uint8


def test_pettingzoo_parallel_api_test_passes_for_a_fleet():
    env = SearchParallelEnv(_d(search={"max_steps": 10}, drone={"count": 3}), "bayes-mid")
    parallel_api_test(env, num_cycles=15)


@pytest.mark.parametrize("method", ["possibilistic", "bayes-true", "bayes-mid:lookahead-2"])
def test_an_agent_taking_the_planners_action_flies_possearch_runs_mission(method):
    d = _d(search={"max_steps": 15})
    env = SearchEnv(d, method)
    env.reset(seed=6)
    rewards = []
    while True:
        _, r, terminated, truncated, info = env.step(env.planner_action())
        rewards.append(r)
        assert not info["replaced"]
        if terminated or truncated:
            break
    assert truncated and not terminated
    live = env.mission_result()
    batch = fly(from_dict(d), method, 6)
    for c in STEP_COLUMNS:
        np.testing.assert_array_equal(live.columns[c], batch.columns[c], err_msg=c)
    # the reward is the information gain of each step (H or G decreasing), exactly
    info = np.concatenate([[1.0], batch.columns["information"]])
    np.testing.assert_allclose(rewards, info[:-1] - info[1:], rtol=0, atol=1e-15)


def test_the_observation_is_the_belief_and_the_pose():
    env = SearchEnv(_d(), "possibilistic")
    obs, info = env.reset(seed=2)
    assert obs["layers"].shape == (2, 18, 20) and obs["layers"].dtype == np.float32
    assert np.all(obs["layers"][1] == 1.0) and np.all(obs["layers"][0] == 0.0)  # ignorance
    np.testing.assert_allclose(obs["pose"], [10_000.0, 0.0, np.pi / 2], rtol=1e-6)
    obs, *_ = env.step(env.planner_action())
    m = env.episode.mission
    g = m.grid
    want = 1.0 - m.belief.maps()["Pi0"].reshape(g.ny, g.nx)
    np.testing.assert_array_equal(obs["layers"][0], want.astype(np.float32))
    assert info["action_mask"].shape == (18,)


def test_an_inadmissible_action_is_replaced_by_the_fallback():
    env = SearchEnv(_d(drone={"start_x_m": 18_500.0, "start_y_m": 9_000.0,
                              "start_heading_deg": 0.0}), "possibilistic")  # fmt: skip
    _, info = env.reset(seed=0)
    # 1.5 km from the east edge heading east: the long straight actions leave S
    bad = np.flatnonzero(info["action_mask"] == 0)
    assert bad.size
    _, _, _, _, info = env.step(int(bad[0]))
    assert info["replaced"]
    x, y, _ = env.episode.mission.poses[0]
    assert 0 <= x <= 20_000 and 0 <= y <= 18_000


def test_ospa_reward_and_the_errors():
    env = SearchEnv(_d(), "bayes-mid", reward="ospa")
    env.reset(seed=3)
    before = env.episode.mission.tracker.ospa
    _, r, *_ = env.step(env.planner_action())
    assert r == pytest.approx((before - env.episode.mission.tracker.ospa) / 1000.0, abs=1e-12)
    with pytest.raises(ConfigError, match="reward"):
        SearchEnv(_d(), "bayes-mid", reward="fun")
    with pytest.raises(ConfigError, match="drone.count"):
        SearchEnv(_d(drone={"count": 2}))
    with pytest.raises(ConfigError, match="action"):
        env.step(99)


def test_an_episode_ends_when_the_drone_is_home():
    env = SearchEnv(_d(drone={"endurance_s": 1500.0}, search={"max_steps": 200}), "bayes-mid")
    env.reset(seed=1)
    for _ in range(200):
        _, _, terminated, truncated, _ = env.step(env.planner_action())
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert env.episode.mission.time_home[0] is not None


def test_a_fleets_step_checks_every_action_before_any_drone_flies():
    """Issue 34: drone 1's bad action used to raise after drone 0 had flown (k advanced,
    clocks 240 and 120)."""
    env = SearchParallelEnv(_d(drone={"count": 2}), "bayes-mid")
    env.reset(seed=1)
    m = env.episode.mission
    for bad in ({"drone_0": 1, "drone_1": -3}, {"drone_0": 1, "drone_1": True},
                {"drone_0": 1, "drone_1": 2.0}, {"drone_0": 1}, [1, 2], None,
                {"drone_0": 1, "drone_1": 2, "drone_7": 0}):  # fmt: skip
        with pytest.raises(ConfigError, match="action"):
            env.step(bad)
        assert m.k == 0 and m.clock == [0.0, 0.0] and len(m.records) == 0, bad
    env.step({"drone_0": np.int64(1), "drone_1": np.array(2)})  # numpy integers are actions
    assert m.k == 1 and m.clock == [120.0, 60.0]  # action 1: 120 s, action 2: 60 s


def test_booleans_are_neither_actions_nor_seeds():
    env = SearchEnv(_d(), "bayes-mid")
    with pytest.raises(ConfigError, match="seed"):
        env.reset(seed=True)
    env.reset(seed=1)
    for bad in (True, np.bool_(True), 1.0, "1", None, [1]):
        with pytest.raises(ConfigError, match="action"):
            env.step(bad)
    assert env.episode.mission.k == 0
    fleet = SearchParallelEnv(_d(drone={"count": 2}), "bayes-mid")
    with pytest.raises(ConfigError, match="seed"):
        fleet.reset(seed=False)
