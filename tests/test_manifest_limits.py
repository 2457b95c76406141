"""Manifest text has size limits: past one, the error names the file and the field."""

from __future__ import annotations

from pathlib import Path

import pytest
from submission_folders import write_submission

from benchmark.harness.submission import MANIFEST_MAX_BYTES, SubmissionError, read_manifest


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("description", "d" * 4001),
        ("version", "1" * 65),
        ("authors", ["a" * 301]),
        ("authors", [f"author {i}" for i in range(51)]),
        ("paper", "p" * 1001),
        ("code", "c" * 301),
    ],
)
def test_text_past_its_limit_is_refused_naming_the_field(
    tmp_path: Path, field: str, value: object
) -> None:
    folder = write_submission(tmp_path / "test_submission", **{field: value})
    with pytest.raises(SubmissionError, match=field) as caught:
        read_manifest(folder)
    assert str(folder / "submission.toml") in str(caught.value)


def test_text_at_its_limit_is_accepted(tmp_path: Path) -> None:
    folder = write_submission(
        tmp_path / "test_submission", description="d" * 4000, authors=["a" * 300] * 50
    )
    assert len(read_manifest(folder).description) == 4000


def test_a_huge_manifest_is_refused_before_it_is_parsed(tmp_path: Path) -> None:
    folder = write_submission(tmp_path / "test_submission")
    manifest = folder / "submission.toml"
    manifest.write_text(manifest.read_text() + "#" * MANIFEST_MAX_BYTES)
    with pytest.raises(SubmissionError, match="byte limit of a manifest"):
        read_manifest(folder)
