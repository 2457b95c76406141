"""Records of a method with several training runs, made without training or playing anything.

A "seeded" method's runs are genuine full-protocol records of other baselines (their lines are
untouched, so every trust check that recomputes metrics from trajectories holds), relabelled in
their provenance as training runs of one trained submission whose manifest declares them. Two
runs that behave as differently as Nearest Frontier and a random walk are runs that disagree.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from benchmark import PACKAGE_ROOT
from benchmark.harness.records import PROVENANCE_FILE
from benchmark.harness.submission import code_digest, read_manifest

NAME = "seeded"


def seeded_code(where: Path, runs: list[int], dataset: str = "usar-v1") -> Path:
    """A trained submission folder ``where/seeded`` declaring ``runs`` for ``dataset``."""
    folder = where / NAME
    shutil.copytree(PACKAGE_ROOT / "baselines" / "random_walk", folder)
    manifest = folder / "submission.toml"
    text = manifest.read_text().replace('"random_walk"', f'"{NAME}"')
    text = text.replace("trained = false\n", "")
    head, _, tail = text.partition("\n[")
    body = f'trained = true\ntrained_on = "{dataset}/train"\n'
    body += f'training_runs = {{"{dataset}" = {json.dumps(runs)}}}\n'
    manifest.write_text(f"{head}\n{body}" + (f"\n[{tail}" if tail else ""))
    return folder


def relabel(source: Path, target: Path, code: Path, training_run: int | None) -> Path:
    """A copy of the record ``source`` at ``target``, made (its provenance says) by ``code``'s
    training run ``training_run``."""
    shutil.copytree(source, target)
    path = target / PROVENANCE_FILE
    prov = json.loads(path.read_text())
    manifest = read_manifest(code)
    prov["submission"].update(
        name=manifest.name,
        version=manifest.version,
        folder=code.resolve().as_posix(),
        manifest=json.loads(manifest.model_dump_json()),
        code_sha256=code_digest(code),
    )
    prov["options"].pop("training_run", None)
    if training_run is not None:
        prov["options"]["training_run"] = training_run
    path.write_text(json.dumps(prov, indent=2))
    return target


def two_run_tree(records: Path, root: Path, runs: tuple[str, str] = ("nearest_frontier",
                 "random_walk"), seeds: tuple[int, int] = (2, 10)) -> Path:  # fmt: skip
    """``root/subs``: the baselines' records of ``records`` and the seeded method's two runs
    (seed ``seeds[i]`` plays as the baseline ``runs[i]`` did); its code in ``root/code``."""
    subs = Path(shutil.copytree(records, root / "subs"))
    code = seeded_code(root / "code", list(seeds))
    for seed, baseline in zip(seeds, runs, strict=True):
        source = records / baseline / "runs" / "usar-v1-test"
        relabel(source, subs / NAME / "runs" / f"usar-v1-test-run{seed}", code, seed)
    return subs
