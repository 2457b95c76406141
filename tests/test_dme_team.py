"""DME-DRL's decision rule for K episodes at once (``benchmark.dme_drl.team`` on the batched
environment's goal actions, ``benchmark.dme_drl.goal_env``) against the per-robot controller the
benchmark runs (``DMEController`` on ``ExplorationEnv``): the same deciders, the same inputs byte
for byte, the same goals and the same episodes."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.api.policy import Action
from benchmark.dataset import load_dataset
from benchmark.dme_drl.controller import DMEController
from benchmark.dme_drl.features import DecisionInputs
from benchmark.dme_drl.goal_env import GoalEnv
from benchmark.dme_drl.team import TeamController
from benchmark.envs.exploration import ExplorationEnv

SEEDS = (11, 12, 13)


def pick(frames: np.ndarray, extras: np.ndarray, mask: np.ndarray) -> int:
    """A direction that depends on the whole input: any difference in it shows as another
    choice sooner or later."""
    allowed = np.flatnonzero(mask)
    return int(
        allowed[(int(frames.astype(np.int64).sum()) + int(extras.sum() * 97)) % len(allowed)]
    )


class Recorder:
    def __init__(self) -> None:
        self.calls: list[DecisionInputs] = []

    def __call__(self, inputs: DecisionInputs) -> int:
        self.calls.append(inputs)
        return pick(inputs.frames, inputs.extras, inputs.mask)


def _singles(dataset: str, seeds: tuple[int, ...], max_cycles: int):
    out = []
    for seed in seeds:
        env = ExplorationEnv(dataset, max_cycles=max_cycles, reward="thesis")
        env.reset(seed=seed)
        recorders = [Recorder() for _ in env.possible_agents]
        robots = [DMEController(env.shape, rec) for rec in recorders]
        out.append((env, recorders, robots))
    return out


@pytest.mark.parametrize("max_cycles", [1000, 12])
def test_k_episodes_decide_as_the_benchmark_s_controllers_do(max_cycles: int) -> None:
    """Three usar-v2 training episodes side by side, until each ends (completed, or cut at 12
    steps, where a run out of time looks at what each robot would decide)."""
    ds = load_dataset("usar-v2")
    queue = list(SEEDS)
    env = GoalEnv(len(SEEDS), ds, "train", None,
                  lambda slot: (queue.pop(0), None) if queue else None,
                  max_cycles=max_cycles, reward="thesis")  # fmt: skip
    obs, _ = env.reset()
    team = TeamController(env.num_envs, env.n_robots, env.shape, True)
    singles = _singles("usar-v2", SEEDS, max_cycles)
    finished: dict[int, bool] = {}
    steps = 0
    while env.active.any():
        active = env.active.copy()
        best = env.slots.best
        decided = team.decide(obs, env.slots.partners(), best, active)
        directions = np.full(decided.shape, -1)
        for k, r in zip(*np.nonzero(decided), strict=True):
            directions[k, r] = pick(team.frames[k, r], team.extras[k, r], team.mask[k, r])
        team.commit(decided, directions, best)
        goals = team.goals(active)
        for k, (single, recorders, robots) in enumerate(singles):
            if not active[k]:
                continue
            calls = [len(rec.calls) for rec in recorders]
            agents = single.possible_agents
            actions = {
                agents[r]: robot.act(single.observe_robot(r)) for r, robot in enumerate(robots)
            }
            for r, rec in enumerate(recorders):
                assert decided[k, r] == (len(rec.calls) > calls[r]), (k, r, steps)
                if decided[k, r]:
                    inputs = rec.calls[-1]
                    assert np.array_equal(inputs.frames, team.frames[k, r])
                    assert inputs.extras.tobytes() == team.extras[k, r].tobytes()
                    assert np.array_equal(inputs.mask, team.mask[k, r])
                action: Action = actions[single.possible_agents[r]]
                w = env.shape[1]
                expected = -1 if action.goal is None else action.goal[0] * w + action.goal[1]
                assert goals[k, r] == expected, (k, r, steps)
            single.step(actions)
        obs, _, completed, _, _ = env.step_goals(goals)
        steps += 1
        if env.final is not None:
            for j, k in enumerate(env.final.slots.tolist()):
                if not active[k]:
                    continue
                single, _, robots = singles[k]
                finished[k] = bool(completed[k])
                assert (
                    env.final.trajectories[j].digest()
                    == single._require_world().trajectory().digest()
                )
                if not completed[k]:  # what a run out of time bootstraps from
                    last = {key: value[j] for key, value in env.final.observations.items()}
                    joint, would = team.peek(k, last)
                    for r, robot in enumerate(robots):
                        peeked = robot.peek(single.observe_robot(r))
                        assert would[r] == (peeked is not None)
                        if peeked is not None:
                            assert np.array_equal(joint["frames"][r], peeked.frames)
                            assert joint["extras"][r].tobytes() == peeked.extras.tobytes()
                            assert np.array_equal(joint["mask"][r], peeked.mask)
                team.reset(k)
    assert sorted(finished) == [0, 1, 2]
    assert all(finished.values()) == (max_cycles == 1000)
