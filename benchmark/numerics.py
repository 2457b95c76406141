"""One CPU code path for PyTorch, so that a training run, and a learned policy's decisions, are
the same bits on every x86-64 machine with AVX2, not only on the machine that made them.

PyTorch picks its vector kernels (ATen), matrix products (MKL) and convolutions (oneDNN) by the
widest instruction set the CPU has. AVX-512 and AVX2 kernels round differently, and training
amplifies one last-digit difference into other weights. Measured (2026-12-22): usar-v2 seed 0
re-trained on an AVX-512 machine matched the shipped log, made on an AVX2 one, for the 100
warm-up episodes, then its first updates' critic loss differed in the 7th digit; pinning one or
two of the three still differed; with all three pinned to AVX2 every episode compared matched.
"""

from __future__ import annotations

import os

PINNED: dict[str, str] = {
    "ATEN_CPU_CAPABILITY": "avx2",  # read when torch is imported
    "MKL_CBWR": "AVX2",  # MKL's conditional numerical reproducibility: read at its first call
    "ONEDNN_MAX_CPU_ISA": "AVX2",  # read when oneDNN first runs
}
"""The variables and the value each is pinned to. A CPU without AVX2 runs its own (older) path."""

NATIVE = "MRE_BENCH_CPU_NUMERICS"
"""Set to ``native``, nothing is pinned: each library takes the CPU's widest path, as runs made
before the pin did (the runs an AVX-512 machine made are reproduced on one that way)."""


def pin_cpu_numerics() -> dict[str, str]:
    """Set each of :data:`PINNED` that the user has not set (a value set is theirs to keep, e.g.
    ``ATEN_CPU_CAPABILITY=default``) and return the values in force. Only a process that has not
    imported torch yet is pinned: the ``mre-bench`` command calls this first, and child processes
    inherit it. ``MRE_BENCH_CPU_NUMERICS=native`` turns the pinning off."""
    if os.environ.get(NATIVE) != "native":
        for name, value in PINNED.items():
            os.environ.setdefault(name, value)
    return cpu_environment()


def cpu_environment() -> dict[str, str]:
    """The pinning variables as this process has them, to hand to a process started with a
    cleared environment (the sandbox)."""
    return {name: os.environ[name] for name in PINNED if name in os.environ}
