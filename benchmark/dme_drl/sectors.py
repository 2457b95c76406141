"""Directions and their frontier targets, DME-DRL's action space: now
:mod:`benchmark.api.sectors`, so that the environment (a lower layer) routes directions the same
way; re-exported here for DME-DRL's modules."""

from __future__ import annotations

from benchmark.api.sectors import N_DIRECTIONS, sector_of, sector_targets

__all__ = ["N_DIRECTIONS", "sector_of", "sector_targets"]
