"""MAPPO with TorchRL on mre_exploration_v1: one policy shared by the robots (each acting on its
own flat observation), a centralised critic, PPO's clipped loss (docs/env.md, "Recipes").

    python docs/recipes/torchrl_ppo.py --iterations 5 --out out/torchrl_ppo

Prints one JSON line per iteration (frames, mean reward, losses) and saves the policy's and
critic's weights to OUT/checkpoint.pt at the end. Needs the `marl` extra.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from tensordict.nn import TensorDictModule
from torch.distributions import Categorical
from torchrl.collectors import SyncDataCollector
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.envs import PettingZooWrapper
from torchrl.modules import MultiAgentMLP, ProbabilisticActor
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from benchmark.envs import mre_exploration_v1

GROUP = "robot"  # TorchRL groups robot_0 .. robot_2 under their common prefix


def make_env(seed: int, max_cycles: int) -> PettingZooWrapper:
    return PettingZooWrapper(
        mre_exploration_v1.parallel_env(observation_format="flat", max_cycles=max_cycles),
        categorical_actions=True,
        return_state=True,
        seed=seed,
    )


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=5)
    parser.add_argument("--frames-per-batch", type=int, default=300)
    parser.add_argument("--max-cycles", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("out/torchrl_ppo"))
    args = parser.parse_args(argv)
    torch.manual_seed(args.seed)
    env = make_env(args.seed, args.max_cycles)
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
    collector = SyncDataCollector(
        env, policy, frames_per_batch=args.frames_per_batch,
        total_frames=args.frames_per_batch * args.iterations,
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

    log: list[dict[str, float]] = []
    for iteration, data in enumerate(collector):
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
