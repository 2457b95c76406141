"""MAPPO (Yu et al. 2022) as trained here with TorchRL: every step, each robot draws a direction
from the shared actor's distribution over its open sectors (with its own seeded generator) and
heads for the nearest frontier of its own map in that sector (``benchmark.mappo.acting``), with
the weights ``submission.toml``'s ``trained_on`` table names for the episode's dataset. Plain
PyTorch: TorchRL trains, it does not run here.
"""

from __future__ import annotations

from pathlib import Path

from benchmark.mappo.acting import shipped_factory

make_policy = shipped_factory(Path(__file__).parent)
