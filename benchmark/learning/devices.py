"""The device a training run asks for (``mre-bench train --device``), checked before anything
is built: every trainer runs the same configuration on the CPU (the default) or on a GPU, and a
device this machine does not have is refused by name, not met as a CUDA error mid-run."""

from __future__ import annotations

import torch


def check_device(device: str, error: type[Exception]) -> torch.device:
    """``device`` as a PyTorch device this machine has (cpu, cuda, cuda:N, mps); else
    ``error`` saying why."""
    try:
        parsed = torch.device(device)
    except (RuntimeError, TypeError, ValueError):
        raise error(
            f"device {device!r} is not a PyTorch device (cpu, cuda, cuda:N or mps)"
        ) from None
    if parsed.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0:
            raise error(f"device {device!r}, but PyTorch {torch.__version__} sees no CUDA device "
                        "here")  # fmt: skip
        if parsed.index is not None and parsed.index >= count:
            raise error(f"device {device!r}, but PyTorch sees {count} CUDA device(s)")
    elif parsed.type == "mps":
        if not torch.backends.mps.is_available():
            raise error(f"device {device!r}, but PyTorch sees no MPS device here")
    elif parsed.type != "cpu":
        raise error(f"device {device!r}: training runs on cpu, cuda or mps")
    return parsed
