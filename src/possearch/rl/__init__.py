"""The search mission as a learning environment (SPEC §11.4; extra ``possearch[rl]``).

:class:`SearchEnv` is a `Gymnasium <https://gymnasium.farama.org>`_ environment over the one
stepper (:class:`~possearch.mission.stepper.Mission`), one drone; :class:`SearchParallelEnv`
is a `PettingZoo <https://pettingzoo.farama.org>`_ parallel environment for a fleet::

    from possearch.rl import SearchEnv

    env = SearchEnv("paper", method="possibilistic")
    obs, info = env.reset(seed=0)
    while True:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        if terminated or truncated:
            break

**Action**: the index of one of the scenario's actions (turn rates x durations, SPEC §5, in
the order of ``possearch methods``; ``env.unwrapped.actions`` names them). An action that is
not admissible (a scan pose outside S, a no-fly zone, endurance; ``info["action_mask"]`` says
which are) is replaced by the §5 fallback (``info["replaced"]``); on its way home (endurance)
the drone flies the return policy whatever the action.

**Observation**: ``"layers"``, the belief's map layers as the outputs hold them (Bayes: the
threat map P; possibilistic: necessity ``1 - Pi0`` and possibility ``Pi1``), float32 of shape
``(layers, ny, nx)`` with row 0 the southern row; ``"pose"``: ``(x_m, y_m, heading_rad)``.

**Reward** (``reward="information"``, the default): the step's information gain, the decrease
of the belief's H (Bayes, SPEC §3) or G (possibilistic, §4), the reward the paper's planners
maximise one step ahead. ``reward="ospa"``: the decrease of OSPA (km) against the true
targets, the score of the experiments (it needs the truth: a simulated environment only).

**Episodes**: ``reset(seed=s)`` draws the targets, the start jitter, the sensing and the
planner's streams of run 0 of seed ``s`` (SPEC §7.1) as ``possearch run --seed s`` does; a
reset without a seed continues with seeds from the environment's own generator. An episode
is truncated after ``search.max_steps`` steps and terminated when the drone is home
(endurance). ``env.unwrapped.planner_action()`` is the method's planner's choice now: an agent
that always takes it flies ``possearch run``'s mission, every ``steps.csv`` column equal.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from possearch.config.schema import Scenario
from possearch.errors import ConfigError
from possearch.methods import parse_method
from possearch.mission.batch import draw_truth, start_poses
from possearch.mission.stepper import Mission
from possearch.planning.base import Plan, end_poses, pick
from possearch.records import presence_layers
from possearch.seeding import drone_sensing, streams
from possearch.world.build import world
from possearch.world.sensor import Simulator

try:
    import gymnasium as gym
    from gymnasium import spaces
except ImportError as exc:  # pragma: no cover - the extra is missing
    raise ImportError(
        "possearch.rl needs the rl extra: pip install 'possearch[rl]' (gymnasium)"
    ) from exc

REWARDS = ("information", "ospa")


def scenario_of(config: Scenario | str | Path | dict) -> Scenario:
    """A scenario from a :class:`Scenario`, a preset name, a TOML file or a config dict."""
    from possearch.config.scenario import from_dict, load_config

    if isinstance(config, Scenario):
        return config
    if isinstance(config, dict):
        return from_dict(config)
    if isinstance(config, Path) or str(config).endswith(".toml"):
        return load_config(None, Path(config), ())
    return load_config(str(config), None, ())


class _Episode:
    """One episode's mission, its truth and its streams (shared by both environments)."""

    def __init__(self, scenario: Scenario, method: str, seed: int) -> None:
        s = streams(seed, 0, method)
        # static targets, or a drift's objects (sensed where they are at each scan's time)
        truth, exclude = draw_truth(s.targets, scenario)
        starts = start_poses(scenario, s.jitter)
        n = starts.shape[0]
        self.sensing = [s.sensing] + [drone_sensing(seed, 0, method, d) for d in range(1, n)]
        self.mission = Mission(scenario, method, truth, starts, planner_rng=s.planner,
                               stop_epsilon=0.0, belief_rng=s.belief, exclude=exclude)  # fmt: skip
        self.targets = self.mission.targets
        w = world(scenario)
        self.simulator = Simulator(w.grid, w.truth)
        self.advice: dict[int, Plan] = {}  # the planner's plans asked for this step

    def admissible(self, drone: int) -> np.ndarray:
        return end_poses(self.mission.view(drone))[3]

    def fly(self, drone: int, action: int) -> bool:
        """Drone ``drone`` flies ``action`` (or the return policy's, or the fallback for an
        inadmissible one); whether the action was replaced."""
        m = self.mission
        m.predict(m.clock[drone])
        plan = m.return_plan(drone)
        replaced = False
        advice = self.advice.get(drone)
        if plan is None and advice is not None and advice.action == action:
            plan = advice  # the planner's own choice, flown as the batch loop flies it
        elif plan is None:
            view = m.view(drone)
            ex, ey, _, ok = end_poses(view)
            if not ok[action]:
                replaced = True
                action = pick(view, np.zeros(ok.size), ex, ey, np.zeros(ok.size, dtype=bool))
            plan = Plan(action, 0)
        gated = m.clear_of_zones(drone, plan)  # the stepper's safety gate (SPEC §11.3)
        replaced |= gated.action != plan.action
        plan = gated
        scans = [self.simulator.scan(self.sensing[drone], x, y, m.truth_at(t))
                 for (x, y, _), t in zip(m.scan_poses(drone, plan), m.scan_times(drone, plan),
                                         strict=True)]  # fmt: skip
        m.apply(drone, plan, scans)
        return replaced

    def advise(self, drone: int) -> int:
        """The method's planner's action for ``drone`` now (its stream advances)."""
        plan = self.mission.plan(drone)
        self.advice[drone] = plan
        return plan.action


def check_action(action: Any, n: int, key: str = "action") -> int:
    """An agent's action as an index ``0..n-1``; anything else (a boolean, a float, a list,
    None, out of range) is refused in one line before anything is flown."""
    if isinstance(action, np.ndarray) and action.shape == () and action.dtype.kind in "iu":
        action = action[()]  # a 0-d integer array, as some agents' libraries return
    ok = isinstance(action, int | np.integer) and not isinstance(action, bool | np.bool_)
    if not ok or not 0 <= int(action) < n:
        raise ConfigError(key, "not an action index", action, f"an integer 0..{n - 1}")
    return int(action)


def check_seed(seed: Any) -> int | None:
    """A reset's seed: None or a non-negative integer (a boolean is refused)."""
    if seed is None:
        return None
    ok = isinstance(seed, int | np.integer) and not isinstance(seed, bool | np.bool_)
    if not ok or int(seed) < 0:
        raise ConfigError("seed", "not a seed", seed, "None or an integer >= 0")
    return int(seed)


class _Common:
    """What both environments share: the scenario, the spaces' parts, observations."""

    def _setup(self, config: Any, method: str, reward: str) -> None:
        if reward not in REWARDS:
            raise ConfigError("reward", "unknown reward", reward, " or ".join(REWARDS))
        self.scenario = scenario_of(config)
        self.method = parse_method(method).name
        self.reward_kind = reward
        w = world(self.scenario)
        self.grid = w.grid
        self.actions = w.actions
        probe = Mission(self.scenario, self.method)
        self.layer_names = list(presence_layers(probe.belief.maps()))
        g = self.grid
        margin = float(self.scenario.drone.speed_mps) * float(np.max(self.actions.duration))
        self.layers_space = spaces.Box(0.0, 1.0, (len(self.layer_names), g.ny, g.nx), np.float32)
        self.pose_space = spaces.Box(
            np.array([-margin, -margin, -math.pi], np.float32),
            np.array([g.width_m + margin, g.height_m + margin, math.pi], np.float32),
        )
        self.episode: _Episode | None = None

    def _layers(self) -> np.ndarray:
        assert self.episode is not None
        g = self.grid
        maps = presence_layers(self.episode.mission.belief.maps())
        return np.stack([maps[n].reshape(g.ny, g.nx) for n in self.layer_names]).astype(np.float32)

    def _pose(self, drone: int) -> np.ndarray:
        assert self.episode is not None
        x, y, th = self.episode.mission.poses[drone].tolist()
        th = (th + math.pi) % (2.0 * math.pi) - math.pi
        return np.array([x, y, th], dtype=np.float32)

    def _score(self) -> float:
        m = self.episode.mission  # type: ignore[union-attr]
        if self.reward_kind == "ospa":
            return -m.tracker.ospa / 1000.0
        return -float(m.belief.information)

    def _info(self) -> dict[str, Any]:
        m = self.episode.mission  # type: ignore[union-attr]
        t = m.tracker
        return {
            "step": m.k,
            "information": float(m.belief.information),
            "ospa_m": float(t.ospa),
            "n_estimates": len(t.cells),
            "true_positives": int(t.tp),
            "targets_detected": int(np.count_nonzero(m.detected)),
            "pos": float(m.accountant.row()[0]),
        }

    def planner_action(self, drone: int = 0) -> int:
        """The method's planner's choice for ``drone`` now (its stream advances, as in a
        batch run: ask once per step)."""
        if self.episode is None:
            raise RuntimeError("call reset() first")
        return self.episode.advise(drone)

    def mission_result(self):
        """The episode so far as a :class:`~possearch.records.MissionResult`."""
        if self.episode is None:
            raise RuntimeError("call reset() first")
        return self.episode.mission.result()


class SearchEnv(_Common, gym.Env):
    """One drone's search as a Gymnasium environment (see the module's docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        config: Scenario | str | Path | dict = "paper",
        method: str = "possibilistic",
        reward: str = "information",
        render_mode: str | None = None,
    ) -> None:
        self._setup(config, method, reward)
        if self.scenario.drone.count != 1:
            raise ConfigError("drone.count", "SearchEnv flies one drone (a fleet: "
                              "SearchParallelEnv)", self.scenario.drone.count, "1")  # fmt: skip
        if render_mode not in (None, "rgb_array"):
            raise ConfigError("render_mode", "unknown render mode", render_mode, "rgb_array")
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(len(self.actions))
        self.observation_space = spaces.Dict({"layers": self.layers_space, "pose": self.pose_space})

    def _obs(self) -> dict[str, np.ndarray]:
        return {"layers": self._layers(), "pose": self._pose(0)}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        seed = check_seed(seed)
        super().reset(seed=seed)
        run_seed = seed if seed is not None else int(self.np_random.integers(0, 2**63 - 1))
        self.episode = _Episode(self.scenario, self.method, int(run_seed))
        info = self._info() | {"action_mask": self._mask(), "seed": int(run_seed)}
        return self._obs(), info

    def _mask(self) -> np.ndarray:
        return self.episode.admissible(0).astype(np.int8)  # type: ignore[union-attr]

    def step(self, action):
        if self.episode is None:
            raise RuntimeError("call reset() before step()")
        action = check_action(action, len(self.actions))
        m = self.episode.mission
        if m.k >= m.max_steps or m.at_home(0):
            raise RuntimeError("the episode is over: call reset()")
        before = self._score()
        m.begin_step()
        replaced = self.episode.fly(0, int(action))
        m.end_step()
        self.episode.advice.clear()
        reward = self._score() - before
        terminated = m.at_home(0)
        truncated = m.k >= m.max_steps and not terminated
        info = self._info() | {"action_mask": self._mask(), "replaced": replaced}
        return self._obs(), float(reward), bool(terminated), bool(truncated), info

    def render(self):
        if self.render_mode != "rgb_array" or self.episode is None:
            return None
        v = self._layers()[0][::-1]  # north up
        img = np.empty(v.shape + (3,), dtype=np.uint8)
        img[..., 0] = np.rint(255 * v)
        img[..., 1] = np.rint(255 * (1.0 - v) * 0.6)
        img[..., 2] = np.rint(255 * (1.0 - v))
        return img


try:  # the fleet's environment, with PettingZoo installed
    from pettingzoo import ParallelEnv
except ImportError:  # pragma: no cover - optional
    ParallelEnv = None  # type: ignore[assignment,misc]


if ParallelEnv is not None:

    class SearchParallelEnv(_Common, ParallelEnv):  # type: ignore[misc,valid-type]
        """A fleet's search as a PettingZoo parallel environment: agent ``drone_i`` chooses
        drone i's action; each step the drones fly in index order on the shared belief
        (sequential, SPEC §10.5), so drone i's action acts on the scans of the drones before
        it. Every agent gets the fleet's reward (the step's information gain, or OSPA
        decrease); its observation adds every drone's pose (``"poses"``, ``(n, 3)``). An
        agent leaves when its drone is home (terminated) or the last step is flown
        (truncated)."""

        metadata = {"name": "possearch_search_v0", "render_modes": []}

        def __init__(
            self,
            config: Scenario | str | Path | dict = "paper",
            method: str = "possibilistic",
            reward: str = "information",
        ) -> None:
            self._setup(config, method, reward)
            n = int(self.scenario.drone.count)
            self.possible_agents = [f"drone_{i}" for i in range(n)]
            self.agents: list[str] = []
            self.render_mode = None
            lo, hi = self.pose_space.low, self.pose_space.high
            self._obs_space = spaces.Dict({
                "layers": self.layers_space,
                "pose": self.pose_space,
                "poses": spaces.Box(np.tile(lo, (n, 1)), np.tile(hi, (n, 1)), dtype=np.float32),
            })  # fmt: skip
            self._act_space = spaces.Discrete(len(self.actions))
            self._rng = np.random.default_rng()

        def observation_space(self, agent: str) -> spaces.Space:
            return self._obs_space

        def action_space(self, agent: str) -> spaces.Space:
            return self._act_space

        def _observations(self) -> dict[str, dict[str, np.ndarray]]:
            layers = self._layers()
            poses = np.stack([self._pose(i) for i in range(len(self.possible_agents))])
            return {a: {"layers": layers, "pose": poses[self.possible_agents.index(a)],
                        "poses": poses} for a in self.agents}  # fmt: skip

        def _masks(self) -> dict[str, dict[str, Any]]:
            ep = self.episode
            assert ep is not None
            base = self._info()
            return {a: base | {"action_mask": ep.admissible(i).astype(np.int8)}
                    for i, a in enumerate(self.possible_agents) if a in self.agents}  # fmt: skip

        def reset(self, seed: int | None = None, options: dict | None = None):
            seed = check_seed(seed)
            if seed is not None:
                self._rng = np.random.default_rng(seed)
                run_seed = int(seed)
            else:
                run_seed = int(self._rng.integers(0, 2**63 - 1))
            self.episode = _Episode(self.scenario, self.method, run_seed)
            self.agents = list(self.possible_agents)
            return self._observations(), self._masks()

        def step(self, actions: dict[str, int]):
            ep = self.episode
            if ep is None or not self.agents:
                raise RuntimeError("the episode is over: call reset()")
            m = ep.mission
            if not isinstance(actions, dict):
                raise ConfigError("actions", "not a dict of agent to action",
                                  type(actions).__name__, "{'drone_0': 3, ...}")  # fmt: skip
            unknown = sorted(str(a) for a in actions if a not in self.possible_agents)
            if unknown:
                raise ConfigError("actions", "unknown agent", unknown[0],
                                  " or ".join(self.possible_agents))  # fmt: skip
            # every action is checked before any drone flies: a bad one leaves the step unflown
            flying = {}
            for i, a in enumerate(self.possible_agents):
                if a in self.agents and not m.at_home(i):
                    flying[a] = check_action(actions.get(a), len(self.actions), f"actions[{a!r}]")
            before = self._score()
            m.begin_step()
            replaced = {}
            for i, a in enumerate(self.possible_agents):
                if a not in flying:
                    m.hold(i)
                    continue
                replaced[a] = ep.fly(i, flying[a])
            m.end_step()
            ep.advice.clear()
            reward = self._score() - before
            live = list(self.agents)
            terminated = {a: m.at_home(self.possible_agents.index(a)) for a in live}
            truncated = {a: m.k >= m.max_steps and not terminated[a] for a in live}
            rewards = {a: float(reward) for a in live}
            obs = self._observations()
            infos = self._masks()
            for a in live:
                infos[a]["replaced"] = replaced.get(a, False)
            self.agents = [a for a in live if not (terminated[a] or truncated[a])]
            return obs, rewards, terminated, truncated, infos


#: ``gymnasium.make("possearch/Search-v0", config=..., method=...)``
if "possearch/Search-v0" not in gym.registry:
    gym.register(id="possearch/Search-v0", entry_point="possearch.rl:SearchEnv")
