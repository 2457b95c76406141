"""The ``marl`` extra: TorchRL and TensorDict, which training needs and inference does not."""

from __future__ import annotations

import importlib

MARL_EXTRA = "pip install -e '.[marl]'"
MODULES = ("torchrl", "tensordict")


class MissingExtraError(RuntimeError):
    """TorchRL or TensorDict is not installed; the message names the module and the extra."""


def require_marl(what: str = "MAPPO's training") -> None:
    """Import TorchRL and TensorDict once, or say which is missing and how to install it."""
    for name in MODULES:
        try:
            importlib.import_module(name)
        except ImportError as exc:
            raise MissingExtraError(
                f"{what} needs the 'marl' extra ({name} is not installed: {exc}): {MARL_EXTRA}"
            ) from None
