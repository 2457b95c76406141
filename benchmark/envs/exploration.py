"""The simulator as a PettingZoo ``ParallelEnv``, for training with any MARL library.

Each agent observes exactly what a policy observes under protocol v1 (its own map, position, the
teammates' last known positions and times, whether its last goal was unreachable); ``state()``
gives a centralised critic every robot's map and position (never the ground truth). Episodes
are drawn from a dataset split by the environment's generator ``np_random``: ``reset(seed=s)``
reseeds it, then picks the map, condition, start corner and a fresh failure schedule;
``reset()`` goes on drawing from it (Gymnasium's seeding); ``options`` may fix any of them.

The team is observed once per step (:meth:`World.observe_team`); rewards, observations,
infos and ``state()`` all read that one observation, and :meth:`ExplorationEnv.observe_robot`
builds a robot's protocol observation at most once a step, when asked. ``docs/env.md``
describes the whole environment.
"""

from __future__ import annotations

import warnings
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from benchmark.api.policy import Action, Cell, Observation
from benchmark.api.protocol import MOVES
from benchmark.api.sectors import N_DIRECTIONS
from benchmark.dataset import Dataset, DatasetError, load_dataset
from benchmark.envs.actions import direction_actions, to_action
from benchmark.envs.arrays import Sizes, check_format, per_robot
from benchmark.envs.directions import add_direction_infos, add_masks, team_targets, with_mask
from benchmark.envs.draws import draw_key
from benchmark.envs.episode_info import EMPTY_EPISODE_INFO, episode_info
from benchmark.envs.rewards import Reward, StepChange, make_reward
from benchmark.envs.seeding import EpisodeGenerator
from benchmark.envs.tally import DISTANCES, tally
from benchmark.envs.team_batch import TeamBatch
from benchmark.sim.episode import EpisodeSpec
from benchmark.sim.maps import UNKNOWN, explorable_mask
from benchmark.sim.schedule import EpisodeKey
from benchmark.sim.world import TeamObservation, World

ACTION_FORMATS = ("moves", "directions")
_STAY = Action(0)


def agent_name(robot: int) -> str:
    return f"robot_{robot}"


class ExplorationEnv(EpisodeGenerator, ParallelEnv):
    """Protocol v1 on a dataset split, with a named reward (:mod:`benchmark.envs.rewards`).

    Actions are move indices (``Discrete(9)``: 0 stay, then N, NE, ..., NW), checked by
    :mod:`benchmark.envs.actions`, or with ``action_format="directions"`` DME-DRL's sectors
    (:mod:`benchmark.envs.directions`); observations are in ``observation_format``
    (:mod:`benchmark.envs.arrays`). A method that decides goals (like DME-DRL) may pass a
    protocol :class:`~benchmark.api.policy.Action` instead, checked like a policy's: the
    simulator then routes it exactly as in the benchmark. An agent left out of ``actions`` stays.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "mre_exploration_v2",
        "render_modes": ["rgb_array"],
        "render_fps": 8,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        dataset: str | Dataset = "usar-v1",
        split: str = "train",
        conditions: list[str] | None = None,
        w_new: float | None = None,
        w_dist: float | None = None,
        *,
        reward: str | Reward | None = None,
        max_cycles: int | None = None,
        render_mode: str | None = None,
        observation_format: str = "dict",
        action_format: str = "moves",
        image_layout: str = "chw",
        egocentric_radius: int | None = None,
        strict: bool = False,
        info_action_mask: bool = False,
    ) -> None:
        """``conditions`` (default: all of the dataset's) are drawn uniformly at each reset;
        ``reward`` is a name in :data:`~benchmark.envs.rewards.REWARDS` or a reward object;
        ``w_new``, ``w_dist`` weigh the thesis reward (0.02, 1), chosen if ``reward`` is not;
        ``max_cycles`` cuts an episode (truncation) after that many steps (default and at most
        the rules' ``t_max``); ``render_mode`` is None or ``"rgb_array"`` (``"human"`` warns
        and is None); the formats are :meth:`_set_formats`'; ``strict`` refuses a masked
        direction (:func:`~benchmark.envs.actions.direction_actions`); ``info_action_mask``
        puts the ``directions`` mask in the infos too."""
        # Why this is long: it declares every attribute of the env, each with its docstring.
        self._set_formats(observation_format, action_format, image_layout, egocentric_radius)
        self.ds = dataset if isinstance(dataset, Dataset) else load_dataset(dataset)
        self.split = split
        names = conditions or [c.name for c in self.ds.conditions]
        self.condition_indices = [self.ds.condition_index(name) for name in names]
        self.reward = make_reward(reward, w_new, w_dist)
        rules = self.ds.rules
        if max_cycles is not None and (isinstance(max_cycles, bool) or max_cycles < 1):
            raise ValueError(f"max_cycles must be a positive number of steps, got {max_cycles!r}")
        self.max_cycles = rules.t_max if max_cycles is None else min(int(max_cycles), rules.t_max)
        """Steps after which an episode is truncated."""
        if render_mode == "human":  # PettingZoo's render_test asks for it to read metadata
            warnings.warn("render_mode 'human' draws nothing here: use 'rgb_array'", stacklevel=2)
            render_mode = None
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            modes = self.metadata["render_modes"]
            raise ValueError(f"render_mode {render_mode!r} is not None or one of {modes}")
        self.render_mode = render_mode
        self.strict = strict
        """Whether a masked direction is a ``ValueError`` (else it goes to the nearest open one)."""
        if info_action_mask and action_format != "directions":
            raise ValueError(f"info_action_mask: action_format {action_format!r} has no mask")
        self.info_action_mask = info_action_mask
        """Whether the infos hold the action mask too (TorchRL 0.11 fails on one in both)."""
        self._taken: tuple[int, list[int]] = (-1, [])
        """The step of the last directions played and the sector each took (-1: none)."""
        self.possible_agents = [agent_name(i) for i in range(rules.n_robots)]
        self.agents: list[str] = []
        h, w = self._shape = self._maps_shape()
        self._make_spaces()
        self._world: World | None = None
        self._team: TeamObservation | None = None
        """This step's observation of the team, whose arrays are handed out as observations."""
        self._maps = np.zeros((0, h, w), dtype=np.int8)
        self._positions = np.zeros((0, 2), dtype=np.int64)
        """The env's own copies of the team's maps and positions, which no caller can change."""
        self._robot_obs: list[Observation | None] = []
        """Protocol observations of this step, built on demand by observe_robot."""
        self._known: list[int] = []
        """Cells each robot's own map knows (obstacles and free, explorable or not)."""
        self._own_explorable: list[int] = []
        """Explorable cells each robot's own map knows, for its own coverage."""
        self._explorable = np.zeros(self._shape, dtype=bool)
        self.spec: EpisodeSpec | None = None
        self.key: EpisodeKey | None = None
        self.last_distance = np.zeros(rules.n_robots)
        """Distance each robot moved in the last step."""

    def _set_formats(
        self, observation_format: str, action_format: str, layout: str, radius: int | None
    ) -> None:
        """``observation_format`` is ``"dict"``, ``"image"``, ``"flat"`` or ``"egocentric"``
        (:data:`~benchmark.envs.arrays.FORMATS`), ``action_format`` ``"moves"`` or
        ``"directions"``, ``image_layout`` ``"chw"`` or ``"hwc"`` (``image`` and
        ``egocentric`` only), ``egocentric_radius`` the egocentric window's (default 18;
        ``docs/env.md``, "Formats")."""
        self._format = check_format(observation_format, layout, radius)
        if action_format not in ACTION_FORMATS:
            raise ValueError(f"action_format {action_format!r} is not one of {ACTION_FORMATS}")
        self.observation_format, self.action_format = observation_format, action_format
        self.image_layout = layout
        self._targets: list[list[Cell | None]] = []
        self._masks = np.zeros((0, N_DIRECTIONS), dtype=np.int8)
        """Each robot's target and mask per direction this step (``directions`` only)."""

    def _maps_shape(self) -> tuple[int, int]:
        """The maps' one shape; with a format whose spaces fit every size, the first map's of
        the split (each episode then has its own)."""
        try:
            h, w = self.ds.manifest.generator.shape
        except DatasetError as exc:  # a PettingZoo env's observation spaces have one shape
            if not self._format.any_size:
                raise DatasetError(
                    f"{self.ds.manifest.id}: ExplorationEnv needs maps of one shape in "
                    f"observation_format {self.observation_format!r}, but {exc} (the "
                    "'egocentric' format takes maps of every size)"
                ) from None
            h, w = self.ds.map(self.split, 0).shape
        return int(h), int(w)

    @property
    def shape(self) -> tuple[int, int]:
        """The maps' height and width (this episode's, where the dataset's maps differ)."""
        return self._shape

    # ------------------------------------------------------------------------------ spaces

    def _make_spaces(self) -> None:
        """One space object per agent, built once: PettingZoo asks for the same object on
        every call (and a library may seed it)."""
        n, fmt = len(self.possible_agents), self._format
        sizes = Sizes(self._shape, n, self.ds.rules.t_max, self.image_layout)
        directions = self.action_format == "directions"
        self.observation_spaces = {}
        for a in self.possible_agents:
            space = fmt.space(sizes)
            self.observation_spaces[a] = with_mask(space) if directions else space
        n_actions = N_DIRECTIONS if directions else len(MOVES)
        self.action_spaces = {a: spaces.Discrete(n_actions) for a in self.possible_agents}
        self._state_space = fmt.state_space(sizes)

    def observation_space(self, agent: str) -> spaces.Space:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.action_spaces[agent]

    @property
    def state_space(self) -> spaces.Box:
        return self._state_space

    # ------------------------------------------------------------------------------ episodes

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Draw an episode from ``np_random`` (reseeded first with ``seed``, if given): the map,
        condition, start and a fresh schedule; or take ``options`` keys ``map``, ``condition``
        (a name), ``start`` (a corner) and ``replicate`` (a frozen one reproduces the
        benchmark's episode exactly)."""
        if seed is not None:
            self.seed_generator(seed)
        self.key = draw_key(self.np_random, self.ds, self.split, self.condition_indices, options)
        spec = self.spec = self.ds.episode(self.key, fresh=True)
        self._shape = (int(spec.grid.shape[0]), int(spec.grid.shape[1]))
        self._world = World(spec.grid, spec.starts, spec.rules, spec.schedule(), spec.sight)
        self._explorable = explorable_mask(spec.grid)
        self.agents = list(self.possible_agents)
        self._observe(placement=True)
        return self._observations(), self._infos()

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        world = self._world
        if world is None or not self.agents:
            raise RuntimeError("call reset() before step()")
        chosen = self._actions(actions, world.step + 1)
        before = (self._known, self._own_explorable, world.coverage)
        world.play(chosen, [None] * len(chosen))
        self._observe()
        rewards = self._rewards(before, self.last_distance)
        complete = world.coverage >= 1.0
        # t_max bounds an episode whatever max_cycles is set to (PettingZoo's tests set it).
        out_of_time = not complete and (world.done or world.step >= self.max_cycles)
        terminations = dict.fromkeys(self.agents, complete)
        truncations = dict.fromkeys(self.agents, out_of_time)
        observations, infos = self._observations(), self._infos(ended=complete or out_of_time)
        if complete or out_of_time:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """What the team knows in the observation format's terms: ``dict``, every robot's own
        map, then a mask of each robot's cell, int8[2N, H, W]; the others, every robot's
        observation stacked (``docs/env.md``, "Formats"): the format's batch state, K = 1."""
        team = self._require_team()
        # The env's own copies: a dict observation hands out views of the team's maps.
        own = TeamBatch.of(team._replace(local_maps=self._maps, positions=self._positions))
        return self._format.state(own, self.image_layout)[0]

    def observe_robot(self, robot: int) -> Observation:
        """The full protocol observation of one robot (messages included), for wrappers; built
        once a step, then shared (its arrays are read-only)."""
        world = self._require_world()
        obs = self._robot_obs[robot]
        if obs is None:
            obs = self._robot_obs[robot] = world.observe(robot)
        return obs

    def render(self) -> np.ndarray | None:
        """uint8[H, W, 3] with ``render_mode="rgb_array"``: the team's known area, frontiers,
        paths and links, drawn as the episode GIFs are (``docs/figures.md``); None otherwise."""
        if self.render_mode is None:
            warnings.warn("render() without a render_mode draws nothing", stacklevel=2)
            return None
        world = self._require_world()
        from benchmark.render.gif import episode_frame  # matplotlib loads only for rendering

        assert self.spec is not None
        self._require_team()
        known = (self._maps != UNKNOWN).any(axis=0)
        return episode_frame(self.spec.grid, world.trajectory(), known)

    def close(self) -> None:
        self._world = None
        self._team = None

    # ------------------------------------------------------------------------------ helpers

    def _require_world(self) -> World:
        if self._world is None:
            raise RuntimeError("call reset() first")
        return self._world

    def _require_team(self) -> TeamObservation:
        if self._team is None:
            raise RuntimeError("call reset() first")
        return self._team

    def _observe(self, placement: bool = False) -> None:
        """The one observation of the team for the coming step, what each map knows, and how
        far each robot moved (``last_distance``; 0 at placement)."""
        team = self._team = self._require_world().observe_team()
        before = team.positions if placement else self._positions
        self._maps, self._positions = team.local_maps.copy(), team.positions.copy()
        self._robot_obs = [None] * len(self.possible_agents)
        known, own, self.last_distance = tally(
            self._maps, self._explorable, before, self._positions, DISTANCES
        )
        self._known, self._own_explorable = known.tolist(), own.tolist()
        if self.action_format == "directions":
            self._targets, self._masks = team_targets(self._maps, self._positions)

    def _actions(self, actions: dict[str, Any], step: int) -> list[Action]:
        """Every robot's checked action (a stay if its agent is left out)."""
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict by agent, got {type(actions).__name__}")
        stray = [a for a in actions if a not in self.action_spaces]
        if stray:
            raise ValueError(f"actions for unknown agents {stray} (agents: {self.possible_agents})")
        if self.action_format == "directions":
            agents, masks = self.possible_agents, self._masks
            chosen, taken = direction_actions(
                agents, actions, self._shape, step, self._targets, masks, self.strict
            )
            self._taken = (step, taken)
            return chosen
        return [
            to_action(agent, actions[agent], robot, self._shape, step)
            if agent in actions
            else _STAY
            for robot, agent in enumerate(self.possible_agents)
        ]

    def _rewards(
        self, before: tuple[list[int], list[int], float], moved: np.ndarray
    ) -> dict[str, float]:
        """Each robot's reward for the step, from what its map and the team's knew ``before``
        (cells, explorable cells, team coverage) and now: the reward's float64[N] as floats."""
        known_before, explorable_before, coverage_before = before
        world = self._require_world()
        cells = world.n_explorable
        change = StepChange(
            known_before, self._known, explorable_before, self._own_explorable,
            round(coverage_before * cells), round(world.coverage * cells), moved, cells,
        )  # fmt: skip
        values = np.asarray(self.reward(change), dtype=np.float64).tolist()
        return dict(zip(self.possible_agents, values, strict=True))

    def _observations(self) -> dict[str, Any]:
        batch = TeamBatch.of(self._require_team())
        observations = per_robot(self._format.encode(batch, self.image_layout))
        if self.action_format == "directions":
            observations = add_masks(observations, self._masks)
        return dict(zip(self.possible_agents, observations, strict=True))

    def _infos(self, ended: bool = False) -> dict[str, dict[str, Any]]:
        """Per agent: its own and the team's coverage, whom it exchanged maps with in the step
        (bool[N] by robot id), whether its move was blocked or its action failed, whether its
        goal was unreachable, and the benchmark's metrics of the episode if the step ``ended``
        it (-1 otherwise, :mod:`benchmark.envs.episode_info`). Fixed keys and shapes, so
        libraries can build specs from them."""
        world, team = self._require_world(), self._require_team()
        # A plain dict: unpacking one into each agent's is cheaper than unpacking a mappingproxy.
        episode = episode_info(world.trajectory(), world.rules) if ended else {**EMPTY_EPISODE_INFO}
        collided, failed = world.step_faults()
        coverage, cells = world.coverage, world.n_explorable
        n = len(self.possible_agents)
        partners = np.zeros((n, n), dtype=bool)
        for i, mates in enumerate(team.exchanged_with):
            if mates:
                partners[i, list(mates)] = True
        infos = {
            agent: {
                "own_coverage": self._own_explorable[i] / cells,
                "team_coverage": coverage,
                "exchanged_with": partners[i],
                "collided": collided[i],
                "action_failed": failed[i],
                "goal_unreachable": team.goal_unreachable[i],
                **episode,
            }
            for i, agent in enumerate(self.possible_agents)
        }
        if self.action_format == "directions":
            step, taken = self._taken  # at reset none is played yet
            taken = taken if step == world.step else [-1] * n
            add_direction_infos(infos, taken, self._masks if self.info_action_mask else None)
        return infos
