"""The actor's test-time forward pass, done once per frame instead of once per decision.

A robot's input at a decision is its last ``HISTORY`` decision frames, and each frame stays in
the input for ``HISTORY`` decisions in a row. The conv stack and the LSTM's input projection see
one frame at a time, so their result for a frame is computed once, when the frame is new, and
kept (:class:`CachedChooser`); only the LSTM's recurrence over the kept projections and the head
run at every decision. It is done in NumPy: a decision is a few dozen operations on vectors of
hundreds of numbers, where PyTorch's per-call cost (module calls, oneDNN's LSTM primitive) was
most of the time.

The arithmetic is the network's (``benchmark.dme_drl.model.Actor``), in float32, in another
order than PyTorch's kernels, so the logits agree with the batch-of-one forward pass
(:func:`~benchmark.dme_drl.model.decision_logits`) to a few float32 rounding steps, not bit for
bit (no exact shortcut exists: PyTorch's own conv gives other bits for one frame than for six).
Where the two best allowed directions are that close (:data:`MARGIN`), the forward pass itself
decides, so the decisions are its decisions; ``tests/test_dme_inference.py`` checks both.

Nothing is shared between robots: each robot's chooser holds its own cache and sees only its own
inputs, as a policy in its own sandbox does.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import torch

from benchmark.dme_drl.features import HISTORY, SELF, DecisionInputs
from benchmark.dme_drl.model import POOLED, Actor, decision_logits, to_planes


def code_planes() -> np.ndarray:
    """float32[256, 3]: the (free, obstacle, own cell) planes of each frame code, indexed by the
    code's byte (unknown, -1, is row 255), as ``model.to_planes`` makes them."""
    table = np.zeros((256, 3), dtype=np.float32)
    table[0, 0] = table[SELF, 0] = table[1, 1] = table[SELF, 2] = 1.0
    return table


PLANES_OF_BYTE = code_planes()


def pool_matrix(size: int, out: int) -> np.ndarray:
    """float32[out, size]: adaptive average pooling along one axis, PyTorch's bins (bin i covers
    floor(i * size / out) .. ceil((i + 1) * size / out))."""
    m = np.zeros((out, size), dtype=np.float32)
    for i in range(out):
        start, end = (i * size) // out, -((-(i + 1) * size) // out)
        m[i, start:end] = 1.0 / (end - start)
    return m


def patch_indices(h: int, w: int, k: int, stride: int, channels: int) -> np.ndarray:
    """int64[oh * ow, k * k * channels]: where each k x k patch at ``stride`` of a channel-last
    array [h, w, channels] lies in its ravelled form, in (row, column, channel) order."""
    rows = np.arange(0, h - k + 1, stride)[:, None, None, None, None]
    cols = np.arange(0, w - k + 1, stride)[None, :, None, None, None]
    dr = np.arange(k)[:, None, None]
    dc = np.arange(k)[None, :, None]
    ch = np.arange(channels)[None, None, :]
    cells = ((rows + dr) * w + (cols + dc)) * channels + ch
    return cells.reshape(len(rows.ravel()) * len(cols.ravel()), k * k * channels)


@dataclass(frozen=True)
class FrameLayout:
    """What the conv stack needs for one map shape: the patches' indices and the pooling."""

    first: np.ndarray
    """Patches of the frame's planes [h, w, 3] for the first conv."""
    second: np.ndarray
    """Patches of the first conv's output [oh * ow, 16] for the second."""
    pool: np.ndarray
    """float32[4 * 4, oh2 * ow2]: the adaptive average pooling of the second conv's output."""


@functools.lru_cache(maxsize=8)
def frame_layout(h: int, w: int) -> FrameLayout:
    oh, ow = (h - 4) // 2 + 1, (w - 4) // 2 + 1
    oh2, ow2 = (oh - 3) // 2 + 1, (ow - 3) // 2 + 1
    pool = np.kron(pool_matrix(oh2, POOLED[0]), pool_matrix(ow2, POOLED[1]))
    return FrameLayout(patch_indices(h, w, 4, 2, 3), patch_indices(oh, ow, 3, 2, 16), pool)


@dataclass(frozen=True)
class NumpyActor:
    """An actor's weights as float32 arrays, arranged for one frame and one decision at a time.

    Conv weights are laid out (row, column, channel) to match :func:`patch_indices`, and W_ih's
    columns (pooled cell, channel) to match the pooled features. The LSTM's gates are reordered
    to (input, forget, output, cell) and the first three scaled by one half, so one ``tanh``
    gives all four: sigmoid(x) = (1 + tanh(x / 2)) / 2, and halving is exact in floating point.
    """

    conv1: np.ndarray  # [4 * 4 * 3, 16]
    bias1: np.ndarray
    conv2: np.ndarray  # [3 * 3 * 16, 32]
    bias2: np.ndarray
    w_ih: np.ndarray  # [4H, CONV_FEATURES]
    bias: np.ndarray  # b_ih + b_hh
    w_hh: np.ndarray  # [4H, H]
    head: np.ndarray  # [8, H + E]
    head_bias: np.ndarray

    @classmethod
    def from_actor(cls, actor: Actor) -> NumpyActor:
        w = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in actor.state_dict().items()}

        def conv(name: str) -> np.ndarray:
            k = w[name]  # [out, in, kh, kw]
            return np.ascontiguousarray(k.transpose(2, 3, 1, 0).reshape(-1, k.shape[0]))

        h = actor.lstm.hidden_size
        # PyTorch's gate order is (i, f, g, o); ours (i, f, o, g), the sigmoid gates halved.
        order = np.r_[0 : 2 * h, 3 * h : 4 * h, 2 * h : 3 * h]
        scale = np.r_[np.full(3 * h, 0.5), np.ones(h)].astype(np.float32)[:, None]
        # W_ih's columns from PyTorch's flatten order (channel, pooled cell) to (cell, channel).
        channels = w["conv.2.bias"].shape[0]
        w_ih = w["lstm.weight_ih_l0"].reshape(4 * h, channels, -1).transpose(0, 2, 1)
        bias = w["lstm.bias_ih_l0"] + w["lstm.bias_hh_l0"]
        return cls(
            conv("conv.0.weight"), w["conv.0.bias"], conv("conv.2.weight"), w["conv.2.bias"],
            np.ascontiguousarray(w_ih.reshape(4 * h, -1)[order] * scale),
            bias[order] * scale[:, 0], np.ascontiguousarray(w["lstm.weight_hh_l0"][order] * scale),
            w["head.weight"], w["head.bias"],
        )  # fmt: skip

    @property
    def hidden(self) -> int:
        return self.w_hh.shape[1]

    def frame_gates(self, frame: np.ndarray) -> np.ndarray:
        """float32[4H]: the LSTM's input projection (both biases included) of one int8 frame:
        its planes through the conv stack, pooled, times W_ih."""
        layout = frame_layout(*frame.shape)
        planes = np.take(PLANES_OF_BYTE, frame.astype(np.int8, copy=False).view(np.uint8), 0)
        x = np.take(planes, layout.first) @ self.conv1  # [oh * ow, 16]
        x += self.bias1
        np.maximum(x, 0.0, out=x)
        y = np.take(x, layout.second) @ self.conv2
        y += self.bias2
        np.maximum(y, 0.0, out=y)
        gates = self.w_ih @ (layout.pool @ y).ravel()
        gates += self.bias
        return gates

    def logits(self, gates: list[np.ndarray], extras: np.ndarray) -> np.ndarray:
        """float32[8]: the head's direction logits (unmasked) after the LSTM's recurrence from a
        zero state over the frames' input projections, oldest first."""
        h = self.hidden
        i, f, o, g = slice(0, h), slice(h, 2 * h), slice(2 * h, 3 * h), slice(3 * h, 4 * h)
        z = np.tanh(gates[0])
        z[: 3 * h] += 1.0  # twice the sigmoid gates
        cell = z[i] * z[g] * 0.5  # the zero state: no forget term
        hidden = z[o] * np.tanh(cell) * 0.5
        for step in gates[1:]:
            z = self.w_hh @ hidden
            z += step
            np.tanh(z, out=z)
            z[: 3 * h] += 1.0
            cell = (z[f] * cell + z[i] * z[g]) * 0.5
            hidden = z[o] * np.tanh(cell) * 0.5
        return self.head @ np.concatenate([hidden, extras]) + self.head_bias


MARGIN = 1e-4
"""Where the two best allowed logits of the fast path are closer than this, relative to the
largest (or 1), the reference forward pass decides instead. Over every decision of the committed
DME-DRL records (204,547) the two paths' logits differ by at most 3.2e-6 of the largest, so a
decision is changed only by an error 30 times larger than any seen."""


class CachedChooser:
    """One robot's best allowed direction at each decision from its actor, each frame's input
    projection kept while the frame is among the robot's last ``HISTORY``; near-ties go to the
    reference forward pass (:data:`MARGIN`)."""

    def __init__(self, actor: Actor, fast: NumpyActor) -> None:
        self.actor = actor
        self.fast = fast
        self.kept: dict[bytes, np.ndarray] = {}
        self.referred = 0
        """Decisions handed to the reference forward pass."""

    def gates(self, frames: np.ndarray) -> list[np.ndarray]:
        """Each frame's input projection, from the cache or computed; the cache then holds
        these frames' only."""
        kept: dict[bytes, np.ndarray] = {}
        for f in frames:
            key = f.tobytes()
            if key not in kept:
                known = self.kept.get(key)
                kept[key] = self.fast.frame_gates(f) if known is None else known
        self.kept = kept
        return [kept[f.tobytes()] for f in frames]

    def logits(self, inputs: DecisionInputs) -> np.ndarray:
        """float32[8]: the fast path's direction logits, unmasked."""
        return self.fast.logits(self.gates(inputs.frames), inputs.extras)

    def __call__(self, inputs: DecisionInputs) -> int:
        allowed = np.flatnonzero(inputs.mask)
        scores = self.logits(inputs)[allowed]
        if len(allowed) > 1:
            second, best = np.partition(scores, -2)[-2:]
            if best - second < MARGIN * max(1.0, float(np.abs(scores).max())):
                self.referred += 1
                return reference_direction(self.actor, inputs)
        return int(allowed[np.argmax(scores)])


def reference_direction(actor: Actor, inputs: DecisionInputs) -> int:
    """The actor's highest-scoring allowed direction by PyTorch's forward pass, a batch of one."""
    with torch.no_grad():
        return int(decision_logits(actor, inputs).argmax(-1).item())


class SlotsChooser:
    """:class:`CachedChooser` for one robot of K episodes at once: each slot's last ``HISTORY``
    frames' LSTM input projections kept (the blank frame's before its first decisions), so a
    decision runs the conv stack on its one new frame, and every slot's decisions of a step are
    one batch. The caller gives each decision's frames with the new one last, the others the
    slot's previous decision's (``benchmark.dme_drl.team.TeamController`` keeps them so), and
    :meth:`reset`s a slot whose episode starts. The arithmetic is the actor's, in PyTorch
    (on its threads: numpy's BLAS would start its own), in another order than its LSTM kernel,
    so near-ties go to the reference forward pass (:data:`MARGIN`), as :class:`CachedChooser`'s
    do."""

    def __init__(self, actor: Actor, k: int, shape: tuple[int, int]) -> None:
        self.actor = actor
        weights = {k: v.detach() for k, v in actor.lstm.named_parameters()}
        self.w_ih, self.w_hh = weights["weight_ih_l0"], weights["weight_hh_l0"]
        self.bias = weights["bias_ih_l0"] + weights["bias_hh_l0"]
        blank = self._gates(np.full((1, *shape), -1, dtype=np.int8))
        self.blank = blank.expand(HISTORY, -1)
        self.gates = self.blank.unsqueeze(0).repeat(k, 1, 1)
        self.referred = 0
        """Decisions handed to the reference forward pass."""

    def _gates(self, frames: np.ndarray) -> torch.Tensor:
        """float32[B, 4H]: the LSTM's input projection of B int8 frames [B, H, W]."""
        with torch.no_grad():
            x = self.actor.conv(to_planes(torch.from_numpy(frames)))
            return torch.addmm(self.bias, x, self.w_ih.T)

    def reset(self, slot: int) -> None:
        self.gates[slot] = self.blank

    def logits(self, slots: np.ndarray, frames: np.ndarray, extras: np.ndarray) -> np.ndarray:
        """float32[B, 8]: the direction logits (unmasked) of B decisions of the slots ``slots``
        (distinct), frames int8[B, HISTORY, H, W] (the new one last), extras [B, E]."""
        index = torch.from_numpy(slots)
        with torch.no_grad():
            gates = torch.cat([self.gates[index, 1:], self._gates(frames[:, -1])[:, None]], 1)
            self.gates[index] = gates
            hidden = cell = torch.zeros(len(slots), self.w_hh.shape[1])
            for t in range(gates.shape[1]):
                z = torch.addmm(gates[:, t], hidden, self.w_hh.T)
                i, f, g, o = z.chunk(4, dim=1)
                cell = torch.sigmoid(f) * cell + torch.sigmoid(i) * torch.tanh(g)
                hidden = torch.sigmoid(o) * torch.tanh(cell)
            head = self.actor.head(torch.cat([hidden, torch.from_numpy(extras)], dim=1))
        return head.numpy()

    def __call__(self, slots: np.ndarray, frames: np.ndarray, extras: np.ndarray,
                 mask: np.ndarray) -> np.ndarray:  # fmt: skip
        """int64[B]: the best allowed direction of B decisions (as :meth:`logits`; mask
        bool[B, 8])."""
        logits = self.logits(slots, frames, extras)
        scores = np.where(mask, logits, -np.inf)
        choice = scores.argmax(axis=1)
        top = np.sort(scores, axis=1)[:, -2:]
        scale = np.maximum(1.0, np.where(mask, np.abs(logits), 0.0).max(axis=1))
        with np.errstate(invalid="ignore"):
            near = (mask.sum(axis=1) > 1) & (top[:, 1] - top[:, 0] < MARGIN * scale)
        for b in np.flatnonzero(near).tolist():
            self.referred += 1
            inputs = DecisionInputs(frames[b], extras[b], mask[b])
            choice[b] = reference_direction(self.actor, inputs)
        return choice.astype(np.int64)
