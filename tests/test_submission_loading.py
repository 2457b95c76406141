"""Loading submission code: compiled caches survive edits elsewhere in the folder, and edited
code is imported afresh."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

POLICY = """
from numba import njit

from benchmark.api.policy import Action


@njit(cache=True)
def choose(step):
    return (step % 8) + 1


class Numba:
    def act(self, obs):
        return Action(move=int(choose(obs.step)))


def make_policy(ctx):
    return Numba()
"""

PLAY = """
import dataclasses, sys
from pathlib import Path
from benchmark.dataset import load_dataset
from benchmark.sim.episode import run_episode
from benchmark.api.protocol import Rules
from benchmark.harness.submission import load_factory
ds = load_dataset("usar-v1")
spec = dataclasses.replace(ds.episode(ds.episode_keys()[0]), rules=Rules(t_max=5),
                           schedule_digest=None)
result = run_episode(load_factory(Path(sys.argv[1]), "policy:make_policy"), spec)
assert result.error is None, result.error
print("ok")
"""


def play(folder: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", PLAY, str(folder)], capture_output=True, text=True, timeout=120
    )


def test_a_numba_cached_policy_loads_after_another_file_of_its_folder_changed(
    tmp_path: Path,
) -> None:
    (tmp_path / "policy.py").write_text(POLICY)
    (tmp_path / "README.md").write_text("first\n")
    first = play(tmp_path)
    assert first.returncode == 0, first.stderr
    assert list((tmp_path / "__pycache__").glob("policy.choose*.nbi")), "numba wrote no cache"
    (tmp_path / "README.md").write_text("second, longer\n")  # the folder's digest changes
    second = play(tmp_path)
    assert second.returncode == 0, second.stderr
