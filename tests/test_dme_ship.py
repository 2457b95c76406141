"""`mre-bench train --ship`: a run ships as the default weights, or as training run S where the
manifest lists ``TRACK/run-S/weights.pt``; the lowest listed run is also the track's default."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from benchmark.harness.submission import SubmissionError
from benchmark.learning.shipping import ship_weights

MANIFEST = """name = "m"
[files]
"t/weights.pt" = "00"
{runs}
"""


def _run(tmp_path: Path, name: str, payload: bytes) -> Path:
    run = tmp_path / name
    run.mkdir()
    (run / "weights.pt").write_bytes(payload)
    (run / "log.csv").write_text(f"episode\n{name}\n")
    (run / "learning_curve.png").write_bytes(b"png")
    (run / "selection.csv").write_text("episode,selected\n50,1\n")
    (run / "machine.json").write_text(f'[{{"cpu": "{name}"}}]\n')
    return run


def _submission(tmp_path: Path, runs: list[int]) -> Path:
    sub = tmp_path / "sub"
    (sub / "t").mkdir(parents=True)
    lines = "\n".join(f'"t/run-{k}/weights.pt" = ""' for k in runs)
    (sub / "submission.toml").write_text(MANIFEST.format(runs=lines))
    return sub


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def test_without_run_entries_a_run_ships_as_the_default(tmp_path: Path) -> None:
    sub = _submission(tmp_path, [])
    digest, shipped = ship_weights(sub, _run(tmp_path, "r", b"A"), "t", seed=3)
    assert shipped == ["t/weights.pt"] and digest == _sha(b"A")
    assert (sub / "t" / "weights.pt").read_bytes() == b"A"
    assert (sub / "t" / "training" / "selection.csv").is_file()
    assert f'"t/weights.pt" = "{_sha(b"A")}"' in (sub / "submission.toml").read_text()


def test_a_listed_run_ships_to_its_folder_and_only_the_lowest_is_the_default(
    tmp_path: Path,
) -> None:
    sub = _submission(tmp_path, [0, 1])
    _, shipped = ship_weights(sub, _run(tmp_path, "r1", b"B"), "t", seed=1)
    assert shipped == ["t/run-1/weights.pt"]
    assert not (sub / "t" / "weights.pt").exists()
    assert (sub / "t" / "training" / "run-1" / "log.csv").read_text() == "episode\nr1\n"
    assert '"r1"' in (sub / "t" / "training" / "run-1" / "machine.json").read_text()
    _, shipped = ship_weights(sub, _run(tmp_path, "r0", b"C"), "t", seed=0)
    assert shipped == ["t/run-0/weights.pt", "t/weights.pt"]
    assert (sub / "t" / "weights.pt").read_bytes() == b"C"
    text = (sub / "submission.toml").read_text()
    assert f'"t/run-1/weights.pt" = "{_sha(b"B")}"' in text
    assert f'"t/run-0/weights.pt" = "{_sha(b"C")}"' in text
    assert f'"t/weights.pt" = "{_sha(b"C")}"' in text


def test_a_seed_with_no_entry_beside_listed_runs_is_refused_naming_the_field(
    tmp_path: Path,
) -> None:
    sub = _submission(tmp_path, [0])
    (sub / "submission.toml").write_text('name = "m"\n[files]\n"t/run-0/weights.pt" = ""\n')
    with pytest.raises(SubmissionError, match=r"field 'files' has no 't/weights.pt' entry"):
        ship_weights(sub, _run(tmp_path, "r", b"D"), "t", seed=2)
    assert not (sub / "t" / "weights.pt").exists()
