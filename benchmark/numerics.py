"""One CPU code path for PyTorch, so that a training run, and a learned policy's decisions, come
out the same bits on another x86-64 machine, not only on the one that made them.

PyTorch picks its vector kernels (ATen), matrix products (MKL) and convolutions (oneDNN) by the
widest instruction set the CPU has, and training amplifies one last-digit difference into other
weights. Measured (2026-12-22), re-training usar-v2 seed 0 against its shipped log, made on an
AMD EPYC (Zen 3, AVX2) with nothing pinned:

- an Intel AVX-512 machine, nothing pinned, or only oneDNN or only MKL: first differs at
  episode 100 or 101 (the first updates); with ATen, oneDNN and MKL all on AVX2, every episode
  compared (103) matched;
- an AMD EPYC Zen 3 with MKL's reproducibility mode set to AVX2: differs at episode 103; with
  MKL left alone (ATen and oneDNN pinned, as they are there anyway), 300 of 300 matched.

MKL's AVX2 mode is Intel's code path: on Intel it replaces the AVX-512 one, on AMD it replaces
MKL's own AMD path. So ATen and oneDNN are pinned everywhere and MKL only on Intel CPUs.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path

PINNED: dict[str, str] = {
    "ATEN_CPU_CAPABILITY": "avx2",  # read when torch is imported
    "ONEDNN_MAX_CPU_ISA": "AVX2",  # read when oneDNN first runs
}
"""Pinned on every CPU. A CPU without AVX2 runs its own (older) path."""

INTEL_ONLY: dict[str, str] = {
    "MKL_CBWR": "AVX2",  # MKL's conditional numerical reproducibility: read at its first call
}
"""Pinned on Intel CPUs only (see the module's docstring)."""

NATIVE = "MRE_BENCH_CPU_NUMERICS"
"""Set to ``native``, nothing is pinned: each library takes the CPU's widest path, as runs made
before the pin did (the runs an AVX-512 machine made are reproduced on one that way)."""

INTEL = "GenuineIntel"


def cpu_vendor() -> str:
    """``GenuineIntel``, ``AuthenticAMD``, ... or ``""`` where the CPU does not say."""
    return _cpuinfo().get("vendor_id", "") or (INTEL if "Intel" in platform.processor() else "")


def cpu_name() -> str:
    """The CPU's marketing name (``AMD EPYC``), or what Python knows of the processor off Linux."""
    return _cpuinfo().get("model name", "") or platform.processor() or platform.machine()


def cpu_model() -> str:
    """The CPU's name, with its family and model numbers where the system gives them
    (``AMD EPYC (family 25, model 1)``): what a run's numerics depend on besides the pins."""
    info = _cpuinfo()
    if "cpu family" in info and "model" in info:
        return f"{cpu_name()} (family {info['cpu family']}, model {info['model']})"
    return cpu_name()


def pinned_for(vendor: str) -> dict[str, str]:
    """The variables pinned, and their values, on a CPU of ``vendor``."""
    return {**PINNED, **(INTEL_ONLY if vendor == INTEL else {})}


def pin_cpu_numerics() -> dict[str, str]:
    """Set each variable pinned for this CPU (:func:`pinned_for`) that the user has not set (a
    value set is theirs to keep, e.g. ``MKL_CBWR=AVX2`` on AMD) and return the values in force.
    Only a process that has not imported torch yet is pinned: the ``mre-bench`` command calls this
    first, and child processes inherit it. ``MRE_BENCH_CPU_NUMERICS=native`` turns it off."""
    if os.environ.get(NATIVE) != "native":
        for name, value in pinned_for(cpu_vendor()).items():
            os.environ.setdefault(name, value)
    return cpu_environment()


def cpu_environment() -> dict[str, str]:
    """The pinning variables as this process has them, to hand to a process started with a
    cleared environment (the sandbox), and to record beside a run."""
    return {name: os.environ[name] for name in (*PINNED, *INTEL_ONLY) if name in os.environ}


def _cpuinfo() -> dict[str, str]:
    """The first processor's fields of ``/proc/cpuinfo`` (empty off Linux)."""
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return {}
    fields: dict[str, str] = {}
    for line in text.split("\n\n", 1)[0].splitlines():
        key, sep, value = line.partition(":")
        if sep:
            fields.setdefault(key.strip(), value.strip())
    return fields
