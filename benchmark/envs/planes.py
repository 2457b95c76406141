"""Image layouts shared by the image-like observation formats (``image``, ``egocentric``):
``chw``, float32 planes first with values 0 to 1, the PyTorch convention; ``hwc``, uint8 planes
last with values 0 to 255, the image convention (SB3's ``is_image_space``; BenchMARL's CNN
wants channels last)."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

IMAGE_LAYOUTS = ("chw", "hwc")
"""``chw``: float32[C, H, W], 0 to 1; ``hwc``: uint8[H, W, C], 0 to 255."""


def planes_box(planes: int, shape: tuple[int, int], layout: str) -> spaces.Box:
    """The Box of ``planes`` planes of ``shape`` in ``layout``."""
    if layout == "hwc":
        return spaces.Box(0, 255, shape=(*shape, planes), dtype=np.uint8)
    return spaces.Box(0, 1, shape=(planes, *shape), dtype=np.float32)


def planes_out(
    k: int, n: int, planes: int, shape: tuple[int, int], layout: str, zeroed: bool = True
) -> tuple[np.ndarray, np.ndarray, float]:
    """An array of K x N images in ``layout`` (``zeroed`` or not), a [K, N, C, H, W] view of it
    to write the planes through, and the value of a full cell (1 or 255)."""
    make = np.zeros if zeroed else np.empty
    if layout == "hwc":
        out = make((k, n, *shape, planes), dtype=np.uint8)
        return out, out.transpose(0, 1, 4, 2, 3), 255.0
    out = make((k, n, planes, *shape), dtype=np.float32)
    return out, out, 1.0


def stack_robots(images: np.ndarray, layout: str) -> np.ndarray:
    """The centralised state of K teams' images: [K, N, C, H, W] as [K, N * C, H, W] (chw),
    [K, N, H, W, C] as [K, H, W, N * C] (hwc); robot 0's planes first."""
    k = images.shape[0]
    if layout == "hwc":
        return images.transpose(0, 2, 3, 1, 4).reshape(k, *images.shape[2:4], -1)
    return images.reshape(k, -1, *images.shape[3:])
