"""A resumed training run cuts its logs back to its checkpoint, whichever trainer writes them."""

from __future__ import annotations

from pathlib import Path

from benchmark.learning.checkpoints import keep_rows_through


def test_rows_after_the_checkpoint_and_a_torn_last_line_are_dropped(tmp_path: Path) -> None:
    log = tmp_path / "log.csv"
    log.write_text("episode,steps\n0,10\n1,11\n2,12\n3,1")  # killed while writing row 3
    keep_rows_through(log, 1)
    assert log.read_text() == "episode,steps\n0,10\n1,11\n"
    keep_rows_through(log, -1)  # no episode done yet: the header alone
    assert log.read_text() == "episode,steps\n"


def test_the_rows_kept_are_chosen_by_number_not_by_position(tmp_path: Path) -> None:
    log = tmp_path / "selection.csv"  # checkpoints every 10 iterations
    log.write_text("iteration,steps\n10,200\n20,150\n30,140\n")
    keep_rows_through(log, 25)
    assert log.read_text() == "iteration,steps\n10,200\n20,150\n"


def test_a_log_with_nothing_to_drop_is_not_rewritten_and_a_missing_one_stays_missing(
    tmp_path: Path,
) -> None:
    log = tmp_path / "log.csv"
    log.write_text("episode,steps\n0,10\n")
    before = log.stat().st_mtime_ns
    keep_rows_through(log, 5)
    assert log.stat().st_mtime_ns == before
    keep_rows_through(tmp_path / "absent.csv", 5)
    assert not (tmp_path / "absent.csv").exists()
