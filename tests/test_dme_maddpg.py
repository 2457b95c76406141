"""MADDPG's update, made cheaper without changing a bit of it: the target actors play only the
rows whose robot decides next (near-ties decided by the whole batch), the actor's step takes no
gradient through the critic's weights, and the pooling that is the identity on 20x20 maps is
skipped; and batched exploration is the batch-of-one exploration."""

from __future__ import annotations

import copy

import numpy as np
import torch
from torch.nn import functional as F

from benchmark.dme_drl.config import TrainingConfig
from benchmark.dme_drl.features import HISTORY, DecisionInputs
from benchmark.dme_drl.maddpg import MADDPG, gumbel_softmax, near_tie, one_hot
from benchmark.dme_drl.model import POOLED, Pool, critic_planes, masked

CONFIG = TrainingConfig(lstm_hidden=16, critic_hidden=32, batch_size=12)
N, E, SHAPE = 3, 14, (20, 20)


def _batch(rng: np.random.Generator, b: int = 12) -> dict[str, np.ndarray]:
    frames = rng.integers(-1, 3, size=(b, N, HISTORY, *SHAPE)).astype(np.int8)
    mask = rng.random((b, N, 8)) < 0.5
    mask[..., 0] |= ~mask.any(-1)
    next_mask = rng.random((b, N, 8)) < 0.5
    next_mask[..., 3] |= ~next_mask.any(-1)
    action = np.where(rng.random((b, N)) < 0.9, rng.integers(0, 8, size=(b, N)), -1)
    return {
        "frames": frames, "extras": rng.random((b, N, E), dtype=np.float32), "mask": mask,
        "action": action.astype(np.int64), "decided": rng.random((b, N)) < 0.6,
        "reward": rng.standard_normal((b, N)).astype(np.float32),
        "next_frames": np.roll(frames, 1, axis=0),
        "next_extras": rng.random((b, N, E), dtype=np.float32),
        "next_mask": next_mask, "next_decided": rng.random((b, N)) < 0.5,
        "done": rng.random(b) < 0.1,
    }  # fmt: skip


def _agent(seed: int = 0) -> MADDPG:
    return MADDPG(CONFIG, N, E, torch.Generator().manual_seed(seed))


def _tensors(batch: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(v) for k, v in batch.items()}


def _whole_batch_next_actions(agent: MADDPG, t: dict[str, torch.Tensor]) -> torch.Tensor:
    """The rule as it was written first: every target actor on the whole batch."""
    actions = one_hot(t["action"])
    out = actions.clone()
    with torch.no_grad():
        for j, target in enumerate(agent.target_actors):
            chosen = masked(target(t["next_frames"][:, j], t["next_extras"][:, j]),
                            t["next_mask"][:, j]).argmax(-1)  # fmt: skip
            fresh = F.one_hot(chosen, 8).float()
            out[:, j] = torch.where(t["next_decided"][:, j].unsqueeze(-1), fresh, actions[:, j])
    return out


def test_the_next_directions_are_the_whole_batch_s_ties_included() -> None:
    rng = np.random.default_rng(0)
    agent = _agent()
    for _ in range(5):
        t = _tensors(_batch(rng))
        mine = agent._next_actions(t, one_hot(t["action"]))
        assert torch.equal(mine, _whole_batch_next_actions(agent, t))
    # A target actor whose logits tie exactly: the whole batch's forward pass decides.
    tied = _agent(1)
    with torch.no_grad():
        for target in tied.target_actors:
            target.head.weight.zero_()
            target.head.bias.copy_(torch.tensor([0.0, 0, 0, 2.0, 0, 2.0, 0, 0]))
    t = _tensors(_batch(rng))
    t["next_mask"][:] = True
    assert near_tie(
        masked(torch.zeros(2, 8) + tied.target_actors[0].head.bias, t["next_mask"][:2, 0])
    )
    assert torch.equal(tied._next_actions(t, one_hot(t["action"])),
                       _whole_batch_next_actions(tied, t))  # fmt: skip
    assert not near_tie(torch.tensor([[0.0, 1.0, -1e9]]))


def test_the_actor_step_without_the_critic_s_gradients_is_the_same_step() -> None:
    rng = np.random.default_rng(1)
    fast = _agent()
    slow = copy.deepcopy(fast)
    t = _tensors(_batch(rng))
    t["decided"][:, 1] = True
    now, actions = critic_planes(t["frames"]), one_hot(t["action"])
    g_fast, g_slow = torch.Generator().manual_seed(7), torch.Generator().manual_seed(7)
    loss = fast._improve_actor(1, t, now, actions, g_fast)
    # As it was first written: the critic's weights take gradients too (cleared before its
    # own next step).
    decided = t["decided"][:, 1]
    logits = slow.actors[1](t["frames"][decided, 1], t["extras"][decided, 1])
    sample = gumbel_softmax(masked(logits, t["mask"][decided, 1]), 1.0, g_slow)
    joint = actions[decided].clone()
    joint[:, 1] = sample
    value = slow.critics[1](now[decided], t["extras"][decided], joint)
    expected = -value.mean() + CONFIG.logit_penalty * (logits**2).mean()
    slow._step(slow.actor_optims[1], slow.actors[1], expected)
    assert loss == expected.item()
    for p, q in zip(fast.actors[1].parameters(), slow.actors[1].parameters(), strict=True):
        assert torch.equal(p, q)
    assert all(p.requires_grad for p in fast.critics[1].parameters())
    assert all(p.grad is None for p in fast.critics[1].parameters())


def test_the_pooling_is_skipped_only_where_it_is_the_identity() -> None:
    pool = Pool(POOLED)
    x = torch.randn(2, 32, *POOLED)
    assert pool(x) is x
    assert torch.equal(torch.nn.AdaptiveAvgPool2d(POOLED)(x), x)  # what it skips
    big = torch.randn(2, 32, 9, 9)
    assert torch.equal(pool(big), torch.nn.AdaptiveAvgPool2d(POOLED)(big))


def test_batched_exploration_of_one_decision_is_the_batch_of_one_s() -> None:
    rng = np.random.default_rng(2)
    agent = _agent()
    b = _batch(rng)
    for r in range(N):
        inputs = DecisionInputs(b["frames"][0, r], b["extras"][0, r], b["mask"][0, r])
        one = agent.explore(r, inputs, torch.Generator().manual_seed(r))
        batch = agent.explore_batch(r, b["frames"][:1, r], b["extras"][:1, r], b["mask"][:1, r],
                                    torch.Generator().manual_seed(r))  # fmt: skip
        assert batch.tolist() == [one]
    many = agent.explore_batch(0, b["frames"][:, 0], b["extras"][:, 0], b["mask"][:, 0],
                               torch.Generator().manual_seed(3))  # fmt: skip
    assert all(b["mask"][i, 0, d] for i, d in enumerate(many.tolist()))
