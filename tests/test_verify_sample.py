"""``verify``'s sample: drawn from the record's digest and a fresh nonce, so an author cannot
know which episodes will be replayed; a printed nonce repeats a sample exactly."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from benchmark import PACKAGE_ROOT
from benchmark.cli.verify import verify
from benchmark.dataset import load_dataset
from benchmark.harness.records import EPISODES_FILE
from benchmark.harness.runner import default_options, run_submission
from benchmark.harness.verify import NONCE_BYTES, fresh_nonce, sample_episodes, verify_run

KEYS = list(range(480))  # stands for a record's episode keys: only their order matters here


@pytest.fixture
def fake_record(tmp_path: Path) -> Path:
    """A folder whose episodes file is all the sample depends on besides the nonce."""
    (tmp_path / EPISODES_FILE).write_text('{"a line": 1}\n{"another": 2}\n')
    return tmp_path


def draw(folder: Path, nonce: bytes, size: int = 20) -> list[int]:
    return sample_episodes(folder, KEYS, size, nonce)  # type: ignore[arg-type]


def test_fresh_nonces_draw_different_samples(fake_record: Path) -> None:
    nonces = [fresh_nonce() for _ in range(8)]
    assert all(len(n) == NONCE_BYTES for n in nonces)
    assert len(set(nonces)) == len(nonces)
    samples = {tuple(draw(fake_record, n)) for n in nonces}
    assert len(samples) == len(nonces)  # C(480, 20) samples: a repeat has no real chance


def test_the_same_nonce_draws_the_same_sample_in_canonical_order(fake_record: Path) -> None:
    nonce = bytes.fromhex("00112233445566778899aabbccddeeff")
    picked = draw(fake_record, nonce)
    assert picked == draw(fake_record, nonce)
    assert len(picked) == 20 and picked == sorted(set(picked))
    assert draw(fake_record, nonce, size=len(KEYS)) == KEYS  # a sample of all is every episode


def test_a_changed_record_draws_another_sample(fake_record: Path) -> None:
    nonces = [bytes([i]) * NONCE_BYTES for i in range(5)]
    before = [draw(fake_record, n) for n in nonces]
    episodes = fake_record / EPISODES_FILE
    episodes.write_text(episodes.read_text().replace("1", "2"))  # a resealed metric, say
    after = [draw(fake_record, n) for n in nonces]
    assert all(b != a for b, a in zip(before, after, strict=True))


# ------------------------------------------------------------------------------ on a real record


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 6-episode record of a copy of Nearest Frontier."""
    folder = tmp_path_factory.mktemp("sub") / "tiny"
    folder.mkdir()
    manifest = (PACKAGE_ROOT / "baselines" / "nearest_frontier" / "submission.toml").read_text()
    (folder / "submission.toml").write_text(manifest.replace("nearest_frontier", "tiny"))
    shutil.copy(PACKAGE_ROOT / "baselines" / "nearest_frontier" / "policy.py", folder)
    out = folder / "runs" / "usar-v1-test"
    summary = run_submission(folder, default_options(load_dataset("usar-v1"), limit=6), out)
    assert summary.ran == 6 and summary.failed == 0
    return out


def test_verify_run_keeps_its_nonce_and_repeats_its_sample(run: Path) -> None:
    first = verify_run(run, sample=3)
    assert first.ok, first.problems
    assert first.nonce is not None and len(first.nonce) == NONCE_BYTES
    again = verify_run(run, sample=3, nonce=first.nonce)
    assert again.ok and again.nonce == first.nonce and again.replayed == first.replayed
    assert len(first.replayed) == 3
    every = verify_run(run, sample=None)
    assert every.nonce is None and every.checked == 6


cli = typer.Typer()
cli.command(name="verify")(verify)


@cli.command()
def _other() -> None:  # a second command, so "verify" stays a subcommand as in mre-bench
    pass


def test_the_command_prints_its_nonce_and_takes_one(run: Path) -> None:
    runner = CliRunner(env={"COLUMNS": "400"})
    fresh = runner.invoke(cli, ["verify", str(run), "--sample", "2"])
    assert fresh.exit_code == 0, fresh.output
    found = re.search(r"nonce: ([0-9a-f]{32})\b", fresh.output)
    assert found, fresh.output
    nonce = found.group(1)
    repeated = runner.invoke(cli, ["verify", str(run), "--sample", "2", "--nonce", nonce])
    assert repeated.exit_code == 0, repeated.output
    assert f"nonce: {nonce}" in repeated.output and "2 episodes replayed" in repeated.output

    every = runner.invoke(cli, ["verify", str(run), "--all"])
    assert every.exit_code == 0 and "nonce" not in every.output
    bad = runner.invoke(cli, ["verify", str(run), "--nonce", "not-hex"])
    assert bad.exit_code == 2 and "option '--nonce'" in bad.output
