"""``mre-bench score``: validate run records, score the complete ones, write the scores file.

Without ``--out`` the file goes to ``out/scores.json``, which git ignores: the published
``leaderboard/scores.json`` is written only by the publishing workflow, which names it
(``mre-bench score submissions/ --out leaderboard/scores.json``), so a contributor who scores
their records never changes a tracked file."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.table import Table

from benchmark import PACKAGE_ROOT
from benchmark.cli.console import err, fail, stdout, styled

if TYPE_CHECKING:
    from benchmark.scoring.scores import Scores


def score(
    root: Annotated[
        Path, typer.Argument(help="Folder of submissions (each with runs/*), or one run.")
    ],
    out: Annotated[
        Path | None,
        typer.Option(
            help="Scores file (default: out/scores.json, which git ignores; the publishing "
            "workflow alone writes leaderboard/scores.json)."
        ),
    ] = None,
) -> None:
    """Validate every run record, score the complete ones, and write the scores file."""
    from benchmark.scoring.scores import SCORES_FILE, write_scores
    from benchmark.scoring.scores import score as score_records

    if not root.is_dir():
        raise fail(f"{root}: not a folder")
    with err.status("scoring") as status:
        scores = score_records(root, progress=lambda rel: status.update(f"reading {rel}"))
    target = out or PACKAGE_ROOT / "out" / SCORES_FILE
    write_scores(scores, target)
    _print_scores(scores)
    for refusal in scores.refused:
        err.print(styled("bold red", "refused", f" {refusal.record}:"), highlight=False)
        for reason in refusal.reasons:
            err.print(f"  {reason}", highlight=False)
    stdout.print(f"scores of {len(scores.entries)} record(s) written to {target}")
    if scores.refused:
        raise typer.Exit(1)


def _print_scores(scores: Scores) -> None:
    by_name = {(e.name, e.dataset): e for e in scores.entries}
    for ranking in scores.rankings:
        table = Table(title=f"{ranking.dataset} {ranking.condition}: ranked by {ranking.metric} "
                      "(= : not distinguishable from the row above, 95 %)")  # fmt: skip
        table.add_column("rank", justify="right")
        table.add_column("method", overflow="fold", min_width=16)  # names are never cut
        for column in ("steps", "distance", "objective", "done", "Δsteps vs ref", "won"):
            table.add_column(column, justify="right")
        for row in ranking.rows:
            entry = by_name[row.name, ranking.dataset]
            cond = next(c for c in entry.conditions if c.condition == ranking.condition)
            m = cond.metrics

            def ci(name: str, digits: int = 1, m: Any = m) -> str:
                e = m[name].estimate
                return f"{e.mean:.{digits}f} [{e.low:.{digits}f}, {e.high:.{digits}f}]"

            vs = m["steps"].vs_reference
            diff = "-" if vs is None else (
                f"{vs.difference.mean:+.1f} [{vs.difference.low:+.1f}, {vs.difference.high:+.1f}]"
            )  # fmt: skip
            table.add_row(
                f"{'=' if row.tied_with_previous else ''}{row.rank}", row.name, ci("steps"),
                ci("distance"), ci("objective", 0), f"{m['completion'].estimate.mean:.0%}", diff,
                "-" if vs is None else f"{vs.won:.0%}",
            )  # fmt: skip
        stdout.print(table)
