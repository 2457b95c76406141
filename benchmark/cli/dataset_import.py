"""``mre-bench dataset import``: freeze a folder of one's own maps as a dataset."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.markup import escape

from benchmark.api.protocol import START_CORNERS
from benchmark.cli.dataset_common import out, print_lines, show_progress, split_sizes

if TYPE_CHECKING:
    from benchmark.dataset import Dataset
    from benchmark.dataset.importer import ImportOptions


def import_(
    src: Annotated[Path, typer.Argument(help="Folder of maps (.png, .npy, .txt; train/ test/).")],
    name: Annotated[str, typer.Option(help="Dataset id, or a name that becomes <name>-v1.")],
    out_dir: Annotated[
        Path | None,
        typer.Option("--out", help="Write here (default: the datasets folder)."),
    ] = None,
    conditions: Annotated[
        str, typer.Option(help="all (ideal + usar), ideal (no failures) or usar.")
    ] = "all",
    corners: Annotated[
        str, typer.Option(help=f"Comma-separated start corners ({', '.join(START_CORNERS)}).")
    ] = ",".join(START_CORNERS),
    replicates: Annotated[int, typer.Option(help="Failure schedules per episode.")] = 3,
    t_max: Annotated[
        int | None, typer.Option(help="Last step (default: max(300, 3/4 of the cells)).")
    ] = None,
    seed: Annotated[int | None, typer.Option(help="Dataset seed (default: from the id).")] = None,
    repair: Annotated[
        bool, typer.Option(help="Clear start cells and fill walled-off cells, not refuse.")
    ] = False,
) -> None:
    """Freeze a folder of your own maps as a dataset that every command can use."""
    from benchmark.dataset import DatasetError, datasets_root
    from benchmark.dataset.importer import ImportOptions, dataset_id

    try:
        id_ = dataset_id(name)
        target = datasets_root() / id_ if out_dir is None else out_dir
        if target.exists():
            raise DatasetError(f"{target} already exists; a frozen dataset never changes")
        options = ImportOptions(
            conditions=conditions,
            start_corners=tuple(c.strip() for c in corners.split(",") if c.strip()),
            replicates=replicates,
            t_max=t_max,
            seed=seed,
            repair=repair,
        )
        ds = _import(src, id_, target, options)
    except (DatasetError, ValueError) as exc:
        print_lines("error:", str(exc))
        raise typer.Exit(1) from None
    _print_imported(ds, target)


def _import(src: Path, id_: str, target: Path, options: ImportOptions) -> Dataset:
    """Import with a progress bar, then load the new dataset back with every check."""
    from benchmark.dataset import load_dataset
    from benchmark.dataset.importer import import_dataset

    with show_progress(f"importing {id_}") as progress:
        import_dataset(src, id_, target, options, progress)
    return load_dataset(target, verify=True)


def _print_imported(ds: Dataset, target: Path) -> None:
    """What was imported, which maps were repaired, and how to find it by id."""
    from benchmark.dataset import datasets_root
    from benchmark.dataset.manifest import ImportedGenerator

    m = ds.manifest
    g = m.generator
    assert isinstance(g, ImportedGenerator)
    repaired = [e.source for e in (*g.train, *g.test) if e.repaired]
    out.print(
        f"[bold green]IMPORTED[/] {escape(m.id)} in {escape(str(target))}: "
        f"{split_sizes(ds)}, "
        f"{ds.n_episodes('test')} test episodes"
        + (f"; repaired: {escape(', '.join(repaired))}" if repaired else "")
    )
    if target.resolve().parent != datasets_root():
        out.print(
            f"to use it by id with run, verify and score: MRE_BENCH_DATASETS={target.parent} "
            f"(datasets are found by id in one folder)"
        )
