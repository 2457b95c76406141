"""DME-DRL (He et al. 2020) as trained here: each robot's actor picks a direction, the robot
heads for the nearest frontier of its own map in that direction, and holds it (see
``benchmark.dme_drl.controller``). At test time the actor's best allowed direction is taken,
with the weights ``submission.toml``'s ``trained_on`` table names for the episode's dataset.
"""

from __future__ import annotations

from pathlib import Path

from benchmark.dme_drl.acting import shipped_factory

make_policy = shipped_factory(Path(__file__).parent)
