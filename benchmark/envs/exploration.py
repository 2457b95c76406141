"""The simulator as a PettingZoo ``ParallelEnv``, for training with any MARL library.

Each agent observes exactly what a policy observes under protocol v1 (its own map, position, the
teammates' last known positions and times, whether its last goal was unreachable); ``state()``
gives a centralised critic every robot's map and position (never the ground truth). Episodes
are drawn from a dataset split: ``reset(seed=s)`` picks the map, condition, start corner and a
fresh failure schedule from ``s``; ``options`` may fix any of them.

PettingZoo and Gymnasium are dependencies of the project (DME-DRL trains on this environment).
"""

from __future__ import annotations

import functools
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from benchmark.api.policy import Action, Observation, check_action
from benchmark.api.protocol import MOVES
from benchmark.dataset import Dataset, DatasetError, load_dataset
from benchmark.sim.episode import EpisodeSpec
from benchmark.sim.maps import UNKNOWN
from benchmark.sim.metrics import step_distances
from benchmark.sim.schedule import EpisodeKey
from benchmark.sim.world import World

FRESH_REPLICATES = 1 << 30
"""Training schedules use replicate numbers from here on, apart from the frozen ones."""


def agent_name(robot: int) -> str:
    return f"robot_{robot}"


class ExplorationEnv(ParallelEnv):
    """Protocol v1 on a dataset split, with the thesis' reward ``w_new * new cells - w_dist * d``.

    Actions are move indices (``Discrete(9)``: 0 stay, then N, NE, ..., NW). A method that
    decides goals (like DME-DRL) may pass a protocol :class:`~benchmark.api.policy.Action` instead,
    checked like a policy's: the simulator then routes it exactly as in the benchmark.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "mre_bench_v1",
        "render_modes": [],
        "is_parallelizable": True,
    }

    def __init__(
        self,
        dataset: str | Dataset = "usar-v1",
        split: str = "train",
        conditions: list[str] | None = None,
        w_new: float = 0.02,
        w_dist: float = 1.0,
    ) -> None:
        """``conditions`` (default: all of the dataset's) are drawn uniformly at each reset;
        ``w_new`` and ``w_dist`` weigh newly known cells and distance (thesis: 0.02 and 1)."""
        self.ds = dataset if isinstance(dataset, Dataset) else load_dataset(dataset)
        self.split = split
        names = conditions or [c.name for c in self.ds.conditions]
        self.condition_indices = [self.ds.condition_index(name) for name in names]
        self.w_new, self.w_dist = w_new, w_dist
        rules = self.ds.rules
        self.possible_agents = [agent_name(i) for i in range(rules.n_robots)]
        self.agents: list[str] = []
        try:
            h, w = self.ds.manifest.generator.shape
        except DatasetError as exc:  # a PettingZoo env's observation spaces have one shape
            raise DatasetError(
                f"{self.ds.manifest.id}: ExplorationEnv needs maps of one shape, but {exc}"
            ) from None
        self._shape = (h, w)
        self._world: World | None = None
        self._known = np.zeros(rules.n_robots, dtype=np.int64)
        self.spec: EpisodeSpec | None = None
        self.key: EpisodeKey | None = None
        self.last_distance = np.zeros(rules.n_robots)
        """Distance each robot moved in the last step."""

    @property
    def shape(self) -> tuple[int, int]:
        """The maps' height and width."""
        return self._shape

    # ------------------------------------------------------------------------------ spaces

    @functools.cache  # noqa: B019  (one space object per agent, as PettingZoo requires)
    def observation_space(self, agent: str) -> spaces.Space:
        h, w = self._shape
        n, t_max = len(self.possible_agents), self.ds.rules.t_max
        return spaces.Dict(
            {
                "local_map": spaces.Box(-1, 1, shape=(h, w), dtype=np.int8),
                "position": spaces.Box(0, max(h, w) - 1, shape=(2,), dtype=np.int64),
                "teammate_positions": spaces.Box(-1, max(h, w) - 1, shape=(n, 2), dtype=np.int64),
                "teammate_seen_at": spaces.Box(-1, t_max, shape=(n,), dtype=np.int64),
                "goal_unreachable": spaces.Discrete(2),
            }
        )

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Space:
        return spaces.Discrete(len(MOVES))

    @property
    def state_space(self) -> spaces.Box:
        h, w = self._shape
        return spaces.Box(-1, 1, shape=(2 * len(self.possible_agents), h, w), dtype=np.int8)

    # ------------------------------------------------------------------------------ episodes

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Draw an episode from ``seed`` (the map, condition, start, and a fresh schedule), or
        take ``options`` keys ``map``, ``condition`` (a name), ``start`` (a corner) and
        ``replicate`` (a frozen one reproduces the benchmark's episode exactly)."""
        rng = np.random.default_rng(seed)
        options = options or {}
        map_index = int(options.get("map", rng.integers(self.ds.split_size(self.split))))
        if "condition" in options:
            condition = self.ds.condition_index(options["condition"])
        else:
            condition = int(rng.choice(self.condition_indices))
        corners = list(self.ds.manifest.start_corners)
        start = corners.index(options["start"]) if "start" in options else int(rng.integers(4))
        replicate = int(options.get("replicate", FRESH_REPLICATES + rng.integers(1 << 30)))
        self.key = EpisodeKey(self.split, map_index, condition, start, replicate)
        spec = self.spec = self.ds.episode(self.key, fresh=True)
        self._world = World(spec.grid, spec.starts, spec.rules, spec.schedule(), spec.sight)
        self.agents = list(self.possible_agents)
        self._known = np.array([self._count_known(i) for i in range(len(self.agents))])
        return self._observations(), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        world = self._world
        if world is None or not self.agents:
            raise RuntimeError("call reset() before step()")
        step = world.step + 1
        chosen = [
            check_action(a, self._shape, robot, step) if isinstance(a, Action) else Action(int(a))
            for robot, a in enumerate(actions.get(agent, 0) for agent in self.possible_agents)
        ]
        before = world.positions()
        world.play(chosen, [None] * len(chosen))
        after = world.positions()
        moved = self.last_distance = step_distances(np.stack([before, after]))[1]
        rewards = {}
        for i, agent in enumerate(self.possible_agents):
            known = self._count_known(i)
            rewards[agent] = float(self.w_new * (known - self._known[i]) - self.w_dist * moved[i])
            self._known[i] = known
        complete = world.coverage >= 1.0
        out_of_time = world.step >= world.rules.t_max and not complete
        terminations = dict.fromkeys(self.agents, bool(complete))
        truncations = dict.fromkeys(self.agents, bool(out_of_time))
        observations = self._observations()
        infos: dict[str, dict] = {a: {} for a in self.agents}
        if complete or out_of_time:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """Every robot's own map, then a mask of each robot's cell: int8[2N, H, W]."""
        world = self._require_world()
        n = len(self.possible_agents)
        h, w = self._shape
        out = np.zeros((2 * n, h, w), dtype=np.int8)
        for i in range(n):
            obs = world.observe(i)
            out[i] = obs.local_map
            out[n + i][obs.position] = 1
        return out

    def observe_robot(self, robot: int) -> Observation:
        """The full protocol observation of one robot (messages included), for wrappers."""
        return self._require_world().observe(robot)

    def close(self) -> None:
        self._world = None

    # ------------------------------------------------------------------------------ helpers

    def _require_world(self) -> World:
        if self._world is None:
            raise RuntimeError("call reset() first")
        return self._world

    def _count_known(self, robot: int) -> int:
        return int((self._require_world().observe(robot).local_map != UNKNOWN).sum())

    def _observations(self) -> dict[str, dict[str, Any]]:
        world = self._require_world()
        out = {}
        for i, agent in enumerate(self.possible_agents):
            obs = world.observe(i)
            out[agent] = {
                "local_map": np.array(obs.local_map),
                "position": np.array(obs.position, dtype=np.int64),
                "teammate_positions": np.array(
                    [p if p is not None else (-1, -1) for p in obs.teammate_positions],
                    dtype=np.int64,
                ),
                "teammate_seen_at": np.array(obs.teammate_seen_at, dtype=np.int64),
                "goal_unreachable": int(obs.goal_unreachable),
            }
        return out
