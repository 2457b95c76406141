"""MAPPO's networks: the sector head applies one function to every direction's own numbers and
starts at zero; masked logits never pick a closed sector (direction 0 where all are closed);
a recurrent network forgets its state where an episode starts."""

from __future__ import annotations

import torch

from benchmark.mappo.features import SECTOR_FEATURES, input_size
from benchmark.mappo.model import Actor, Critic, masked_logits

SIZE = input_size(2)


def _actor(**kwargs: object) -> Actor:
    return Actor(SIZE, 16, 1, generator=torch.Generator().manual_seed(0), **kwargs)  # type: ignore[arg-type]


def _run(net: torch.nn.Module, x: torch.Tensor, starts: torch.Tensor | None = None) -> torch.Tensor:
    batch = x.shape[1]
    starts = torch.zeros(x.shape[:2], dtype=torch.bool) if starts is None else starts
    with torch.no_grad():
        return net(x, torch.zeros(batch, 16), starts)[0]


def test_the_sector_head_starts_at_zero_and_treats_every_direction_alike() -> None:
    plain, headed = _actor(), _actor(sector_head=True)
    x = torch.rand(1, 4, SIZE)
    assert torch.equal(_run(plain, x), _run(headed, x))  # zero at the start
    with torch.no_grad():
        headed.sector.weight.copy_(torch.tensor([[0.5, 3.0, 1.0]]))  # type: ignore[union-attr]
    base = _run(plain, x)
    term = _run(headed, x) - base
    numbers = x[..., -SECTOR_FEATURES:].reshape(1, 4, 3, 8)
    expected = 0.5 * numbers[:, :, 0] + 3.0 * numbers[:, :, 1] + 1.0 * numbers[:, :, 2]
    torch.testing.assert_close(term, expected)
    # Permuting the directions' numbers permutes the sector term the same way.
    order = torch.tensor([3, 0, 7, 1, 6, 2, 5, 4])
    permuted = x.clone()
    permuted[..., -SECTOR_FEATURES:] = numbers[..., order].reshape(1, 4, -1)
    moved = _run(headed, permuted) - _run(plain, permuted)
    torch.testing.assert_close(moved, term[..., order])


def test_masked_logits_pick_open_sectors_only() -> None:
    logits = torch.arange(8, dtype=torch.float32).repeat(3, 1)
    masks = torch.tensor([[1, 1, 0, 0, 0, 0, 0, 0], [0] * 8, [0, 0, 0, 1, 0, 0, 0, 1]])
    masked = masked_logits(logits, masks.bool())
    assert torch.argmax(masked, dim=-1).tolist() == [1, 0, 7]
    probs = torch.softmax(masked, dim=-1)
    assert float(probs[0, 2:].sum()) == 0.0 and float(probs[1, 0]) == 1.0


def test_a_recurrent_network_forgets_its_state_where_an_episode_starts() -> None:
    for net in (Actor(SIZE, 16, 1, recurrent=True), Critic(SIZE, 16, 1, recurrent=True)):
        x = torch.rand(6, 2, SIZE)
        starts = torch.zeros(6, 2, dtype=torch.bool)
        starts[3, 0] = True  # column 0 begins a new episode at step 3
        whole = _run(net, x, starts)
        fresh = _run(net, x[3:])
        torch.testing.assert_close(whole[3:, 0], fresh[:, 0])
        assert not torch.allclose(whole[3:, 1], fresh[:, 1])  # column 1 carries its state
