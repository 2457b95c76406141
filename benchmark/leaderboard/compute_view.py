"""The compute each method used on a track, from its run records: wall time per episode (each
record's ``timings.jsonl``), CPU time per episode where a record holds it (``cpu_s``:
in-process records made from 2026-12-24 on; the page says "not recorded" for the rest), and the
machines and workers that ran them (``provenance.json``). Wall times of runs made on different
machines, loads or worker counts do not compare closely; the table names each so a reader can
judge.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from benchmark.harness.records import TIMINGS_FILE, RecordError, read_provenance
from benchmark.leaderboard.text import method_page
from benchmark.scoring.scores import Entry


@dataclass
class ComputeRow:
    name: str
    href: str
    swatch: str
    runs: int
    episodes: int
    wall_median: str
    wall_mean: str
    wall_total: str
    cpu: str
    """CPU seconds per episode (mean), or why there are none."""
    machines: str
    """The machines and how the runs were made (workers, isolation)."""
    note: str = ""
    mean_s: float = float("inf")
    """Mean wall seconds per episode (the table's order)."""


def _seconds(value: float) -> str:
    if value >= 3600:
        return f"{value / 3600:.1f} h"
    if value >= 60:
        return f"{value / 60:.1f} min"
    return f"{value:.3g} s"


def _timings(folder: Path) -> tuple[list[float], list[float]] | None:
    """(wall, cpu) seconds of each episode of a record; None if it has no readable timings."""
    try:
        lines = (folder / TIMINGS_FILE).read_text(encoding="utf-8").splitlines()
        rows = [json.loads(line) for line in lines if line.strip()]
    except (OSError, ValueError):
        return None
    wall = [float(r["wall_s"]) for r in rows if isinstance(r, dict) and "wall_s" in r]
    cpu = [float(r["cpu_s"]) for r in rows if isinstance(r, dict) and "cpu_s" in r]
    return wall, cpu


def _machines(folders: list[Path]) -> str:
    seen: dict[str, None] = {}
    for folder in folders:
        try:
            p = read_provenance(folder)
        except (RecordError, OSError, ValidationError):
            continue
        for s in p.sessions:
            where = s.machine.cpu or s.machine.processor
            how = "isolated" if p.options.isolated else "in-process"
            workers = f"{s.workers} worker{'s' if s.workers != 1 else ''}"
            seen[f"{s.machine.cpus} CPUs ({where}), {workers}, {how}"] = None
    return "; ".join(seen) or "not recorded"


def compute_row(entry: Entry, records_root: Path, swatch: str) -> ComputeRow:
    """One method's compute on its entry's track, over every training run's record."""
    folders = [records_root / f for f in (entry.records or [entry.record])]
    found = [t for f in folders if (t := _timings(f)) is not None]
    wall = np.array([w for t in found for w in t[0]])
    cpu = np.array([c for t in found for c in t[1]])
    row = ComputeRow(entry.name, method_page(entry.name), swatch, len(folders), int(wall.size),
                     "–", "–", "–", "not recorded (the runner records wall time only)",
                     _machines(folders))  # fmt: skip
    if wall.size == 0:
        row.note = "no readable timings"
        return row
    row.wall_median = _seconds(float(np.median(wall)))
    row.mean_s = float(wall.mean())
    row.wall_mean = _seconds(row.mean_s)
    row.wall_total = _seconds(float(wall.sum()))
    if cpu.size == wall.size:
        row.cpu = _seconds(float(cpu.mean()))
    if len(found) < len(folders):
        row.note = f"timings of {len(found)} of {len(folders)} records"
    return row


def compute_rows(
    entries: list[Entry], records_root: Path, swatches: dict[str, str]
) -> list[ComputeRow]:
    """Every method of a track, fastest first by mean wall time per episode."""
    rows = [compute_row(e, records_root, swatches.get(e.name, "")) for e in entries]
    return sorted(rows, key=lambda r: (r.mean_s, r.name))
