"""Writing replay frames as one GIF: a palette shared by every frame, exact for flat colours."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image

from benchmark.render.draw import rgba


def write_gif(frames: list[np.ndarray], path: Path, fps: int, exact: Sequence[str]) -> None:
    """The frames as one GIF on one palette, ``fps`` a second, the last frame held longer."""
    indexed = _indexed(frames, _palette(frames, exact))
    delay = round(1000 / fps)
    durations = [delay] * len(indexed)
    durations[-1] = max(delay, 1500)
    indexed[0].save(
        path,
        format="GIF",
        save_all=True,
        append_images=indexed[1:],
        duration=durations,
        loop=0,
        optimize=False,
    )


def _palette(frames: list[np.ndarray], exact: Sequence[str], colours: int = 128) -> np.ndarray:
    """uint8[K, 3]: one palette for every frame, the ``exact`` colours first.

    The rest is adapted to the first, middle and last frames, for the blends that antialiasing
    makes at edges; flat areas (cells, background, markers) keep their exact colour.
    """
    picks = np.concatenate([frames[0], frames[len(frames) // 2], frames[-1]], axis=0)
    adaptive = Image.fromarray(picks).quantize(colors=colours, method=Image.Quantize.MEDIANCUT)
    learned = np.array(adaptive.getpalette() or [], dtype=np.uint8)[: 3 * colours].reshape(-1, 3)
    fixed = rgba(tuple(dict.fromkeys(exact)))[:, :3]
    return np.concatenate([fixed, learned])[:256]


def _indexed(frames: list[np.ndarray], palette: np.ndarray) -> list[Image.Image]:
    """Each RGB frame as a palette image, every pixel mapped to its nearest palette colour.

    Nearest is exact (pillow's own mapping looks colours up at reduced precision, which turns
    white into a near-white): each distinct colour is matched once and kept in a lookup table.
    """
    lut = np.full(1 << 24, -1, dtype=np.int16)
    pal = palette.astype(np.int32)
    flat_palette = palette.tobytes()
    out = []
    for rgb in frames:
        h, w = rgb.shape[:2]
        c = rgb.astype(np.int32)
        key = (c[..., 0] << 16) | (c[..., 1] << 8) | c[..., 2]
        idx = lut[key]
        if (idx < 0).any():
            new = np.unique(key[idx < 0])
            cols = np.stack([new >> 16, (new >> 8) & 255, new & 255], axis=1)
            d = ((cols[:, None, :] - pal[None, :, :]) ** 2).sum(axis=-1)
            lut[new] = d.argmin(axis=1)
            idx = lut[key]
        im = Image.frombytes("P", (w, h), idx.astype(np.uint8).tobytes())
        im.putpalette(flat_palette)
        out.append(im)
    return out
