"""``mre-bench compare``: two run folders, paired over their shared episodes, as tables or JSON."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from benchmark.cli.console import fail, stdout, styled

if TYPE_CHECKING:
    from rich.text import Text

    from benchmark.scoring.compare import Comparison, MetricComparison, RunSide


def compare_runs(
    a: Annotated[
        Path, typer.Argument(metavar="A", help="Run folder A (what `mre-bench run` wrote).")
    ],
    b: Annotated[Path, typer.Argument(metavar="B", help="Run folder B, of the same dataset.")],
    json_path: Annotated[
        Path | None, typer.Option("--json", help="Also write the comparison as JSON here.")
    ] = None,
) -> None:
    """Compare two runs over the episodes both recorded, paired: A - B with 95 % intervals.

    Per condition and overall, each metric's mean in A and in B, the paired difference A - B
    with its stratified bootstrap interval, and the share of episodes where A was better. Any
    split or subset, complete or partial; refused (exit 2) when the runs are of different
    datasets, dataset manifests or protocols, share no episode, or a record fails its checks."""
    import json

    from benchmark.scoring.compare import CompareError, compare

    try:
        result = compare(a, b)
    except CompareError as exc:
        raise fail(str(exc)) from None
    _print(result)
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps(result.to_json(), indent=1) + "\n"
        json_path.write_text(text, encoding="utf-8")
        stdout.print(f"comparison written to {json_path}", highlight=False)


def _describe(label: str, side: RunSide) -> str:
    whole = "complete" if side.recorded == side.selected else "partial"
    torn = "; its cut-short last line left out" if side.torn_tail else ""
    return (
        f"{label}: {side.name} {side.version}, {side.split}, {side.recorded} of {side.selected} "
        f"episodes ({whole}{torn}): {side.folder}"
    )


def _number(metric: str, value: float, sign: bool = False) -> str:
    digits = 2 if metric == "completion" else 0 if metric == "objective" else 1
    return f"{value:{'+' if sign else ''}.{digits}f}"


def _verdict(m: MetricComparison) -> Text:
    from rich.text import Text

    if not m.distinguishable:
        return Text("-")
    a_wins = (m.difference.mean > 0) == m.higher_is_better
    return styled("green", "A") if a_wins else styled("red", "B")


def _print(result: Comparison) -> None:
    from rich import box
    from rich.table import Table

    stdout.print(_describe("A", result.a), highlight=False)
    stdout.print(_describe("B", result.b), highlight=False)
    stdout.print(
        f"shared: {result.shared} episodes of {result.dataset}; difference A - B, 95 % "
        "stratified bootstrap interval; ↓/↑: lower/higher is better; 'A won': share of episodes "
        "where A was strictly better; 'better': the one the interval favours, if it excludes 0",
        highlight=False,
    )
    for group in result.groups:
        maps = f"{group.maps} map{'s' if group.maps != 1 else ''}"
        title = (f"{group.condition}: {group.episodes} shared episodes on {maps} (failed: A "
                 f"{group.failed_a}, B {group.failed_b})")  # fmt: skip
        table = Table(title=title, box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True)
        table.add_column("metric", no_wrap=True)
        for column in ("A", "B", "A - B [95 %]", "A won", "better"):
            table.add_column(column, justify="right", no_wrap=True)
        for m in group.metrics:
            e = m.difference
            diff = (f"{_number(m.metric, e.mean, True)} [{_number(m.metric, e.low, True)}, "
                    f"{_number(m.metric, e.high, True)}]")  # fmt: skip
            table.add_row(
                f"{m.metric} {'↑' if m.higher_is_better else '↓'}", _number(m.metric, m.mean_a),
                _number(m.metric, m.mean_b), diff, f"{m.a_better:.0%}", _verdict(m),
            )  # fmt: skip
        stdout.print(table)
