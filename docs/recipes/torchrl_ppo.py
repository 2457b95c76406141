"""MAPPO with TorchRL on mre_exploration_v2's batched environment: K episodes stepped together as
one TorchRL env, one policy shared by the robots (each acting on its own flat observation), a
centralised critic, PPO's clipped loss (docs/env.md, "Recipes").

    python docs/recipes/torchrl_ppo.py --iterations 5 --out out/torchrl_ppo

Prints one JSON line per iteration (frames, mean step reward, losses, and the episodes that
ended in it: how many, their mean return, steps and final coverage, null when none ended) and
saves the policy's and critic's weights to OUT/checkpoint.pt at the end. Needs the `marl` extra.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch.distributions import Categorical
from torchrl.collectors import SyncDataCollector
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.envs import RewardSum, TransformedEnv
from torchrl.modules import MultiAgentMLP, ProbabilisticActor
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from benchmark.envs.batched_torchrl import GROUP, BatchedTorchRLEnv


def make_env(envs: int, seed: int, max_cycles: int, threads: int = 1) -> TransformedEnv:
    """``envs`` episodes in lockstep (slot k seeded ``seed + k``, stepped on ``threads`` of
    numba's threads), v2's ``score`` reward; each robot's running return at ``(GROUP,
    "episode_reward")``, zeroed when its slot resets. No ``state``: the critic reads the robots'
    observations, and the collector copies half the bytes without it."""
    env = BatchedTorchRLEnv(
        envs, seed=seed, return_state=False, observation_format="flat", max_cycles=max_cycles,
        threads=threads,
    )  # fmt: skip
    return TransformedEnv(
        env, RewardSum(in_keys=[(GROUP, "reward")], out_keys=[(GROUP, "episode_reward")])
    )


def ended_episodes(data: TensorDictBase) -> dict[str, Any]:
    """How many episodes ended in ``data`` ([K, T] steps), their mean undiscounted return (over
    robots), steps and final coverage (the episode_ infos of the step that ended each), None
    when none ended."""
    ended = data["next", "done"][..., 0]  # [K, T]
    n = int(ended.sum())
    if n == 0:
        return {"episodes": 0, "episode_return": None, "episode_steps": None,
                "episode_coverage": None}  # fmt: skip
    returns = data["next", GROUP, "episode_reward"][..., 0].mean(-1)[ended]
    info = data["next", GROUP, "info"]
    return {
        "episodes": n,
        "episode_return": returns.mean().item(),
        "episode_steps": info["episode_steps"][..., 0][ended].mean().item(),
        "episode_coverage": info["episode_coverage"][..., 0][ended].mean().item(),
    }


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--envs", type=int, default=16, help="episodes stepped together")
    parser.add_argument("--frames-per-batch", type=int, default=1600, help="team-steps, all envs")
    parser.add_argument("--max-cycles", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="PyTorch's (docs/env.md)")
    parser.add_argument("--env-threads", type=int, default=1, help="the batched env's (numba)")
    parser.add_argument("--out", type=Path, default=Path("out/torchrl_ppo"))
    args = parser.parse_args(argv)
    if args.frames_per_batch % args.envs:
        parser.error(f"--frames-per-batch {args.frames_per_batch} is not a multiple of "
                     f"--envs {args.envs}")  # fmt: skip
    # One thread each: on a busy 2-core machine PyTorch's default (a thread a core) and two of
    # numba's ran an iteration 3 to 6 times slower (docs/env.md, "Recipes").
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    env = make_env(args.envs, args.seed, args.max_cycles, args.env_threads)
    n_agents = len(env.group_map[GROUP])
    n_obs = env.observation_spec[GROUP, "observation"].shape[-1]
    n_actions = env.full_action_spec[GROUP, "action"].space.n

    policy_net = MultiAgentMLP(
        n_agent_inputs=n_obs, n_agent_outputs=n_actions, n_agents=n_agents,
        centralised=False, share_params=True, depth=2, num_cells=64,
    )  # fmt: skip
    logits = TensorDictModule(
        policy_net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "logits")]
    )
    policy = ProbabilisticActor(
        logits,
        spec=env.full_action_spec[GROUP, "action"],
        in_keys={"logits": (GROUP, "logits")},
        out_keys=[(GROUP, "action")],
        distribution_class=Categorical,
        return_log_prob=True,
        log_prob_key=(GROUP, "sample_log_prob"),
    )
    critic_net = MultiAgentMLP(
        n_agent_inputs=n_obs, n_agent_outputs=1, n_agents=n_agents,
        centralised=True, share_params=True, depth=2, num_cells=64,
    )  # fmt: skip
    critic = TensorDictModule(
        critic_net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "state_value")]
    )
    # return_same_td: the collector hands out its own buffer, not a copy a batch; each batch is
    # copied into the replay buffer and read before the next one is collected.
    collector = SyncDataCollector(
        env, policy, frames_per_batch=args.frames_per_batch,
        total_frames=args.frames_per_batch * args.iterations, return_same_td=True,
    )  # fmt: skip
    buffer = ReplayBuffer(
        storage=LazyTensorStorage(args.frames_per_batch),
        sampler=SamplerWithoutReplacement(),
        batch_size=args.frames_per_batch // 4,
    )
    loss_module = ClipPPOLoss(
        actor_network=policy, critic_network=critic, clip_epsilon=0.2, entropy_coeff=0.01,
        normalize_advantage=False,
    )  # fmt: skip
    loss_module.set_keys(
        reward=(GROUP, "reward"), action=(GROUP, "action"),
        sample_log_prob=(GROUP, "sample_log_prob"), value=(GROUP, "state_value"),
        done=(GROUP, "done"), terminated=(GROUP, "terminated"),
    )  # fmt: skip
    loss_module.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    optimiser = torch.optim.Adam(loss_module.parameters(), lr=3e-4)

    log: list[dict[str, Any]] = []
    for iteration, data in enumerate(collector):  # data: [K, T], T = frames per batch / K
        with torch.no_grad():
            loss_module.value_estimator(
                data, params=loss_module.critic_network_params,
                target_params=loss_module.target_critic_network_params,
            )  # fmt: skip
        buffer.extend(data.reshape(-1))
        for _ in range(4):  # epochs
            for _ in range(args.frames_per_batch // buffer.batch_size):
                batch = buffer.sample()
                losses = loss_module(batch)
                loss = losses["loss_objective"] + losses["loss_critic"] + losses["loss_entropy"]
                optimiser.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(loss_module.parameters(), 1.0)
                optimiser.step()
        collector.update_policy_weights_()
        row = {
            "iteration": iteration,
            "frames": (iteration + 1) * args.frames_per_batch,
            "mean_reward": data["next", GROUP, "reward"].mean().item(),
            "loss_objective": losses["loss_objective"].item(),
            "loss_critic": losses["loss_critic"].item(),
            "loss_entropy": losses["loss_entropy"].item(),
            **ended_episodes(data),
        }
        log.append(row)
        print(json.dumps(row), flush=True)
    collector.shutdown()
    args.out.mkdir(parents=True, exist_ok=True)
    torch.save(
        {"policy": policy.state_dict(), "critic": critic.state_dict()},
        args.out / "checkpoint.pt",
    )
    return log


if __name__ == "__main__":
    main()
