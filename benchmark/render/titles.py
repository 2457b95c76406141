"""The title of an episode figure: which method played which episode, every field named."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class EpisodeLabel:
    """Everything that names an episode and the method that played it."""

    method: str
    """The submission's name, e.g. ``nearest_frontier``."""
    dataset: str
    """The dataset id, e.g. ``usar-v1``."""
    split: str
    map_index: int
    condition: str
    """The condition's name, e.g. ``comm-80``."""
    start: str
    """The start corner, e.g. ``top-left``."""
    replicate: int
    """The failure-schedule replicate."""

    def parts(self) -> tuple[str, str]:
        """The method and map, then the condition, start and replicate."""
        return (
            f"{self.method} · {self.dataset} {self.split} map {self.map_index}",
            f"{self.condition} · start {self.start} · replicate {self.replicate}",
        )

    def text(self, lines: int = 1) -> str:
        """On one line, or on two (method and map; condition, start, replicate) for narrow
        figures."""
        first, second = self.parts()
        return f"{first}\n{second}" if lines > 1 else f"{first} · {second}"
