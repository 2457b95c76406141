"""The warm-up episode: a submission with numba kernels of its own compiles them before its first
timed decision, in ``mre-bench run`` and in the check's child alike, so a slow compile (on a
fresh clone, on a loaded machine) does not fail the first episodes; the warm-up never shows a
dataset map, and a submission without kernels gets none, its first decision timed as always."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from submission_folders import write_submission

from benchmark.dataset import load_dataset
from benchmark.harness.check_child import play_in_child
from benchmark.harness.check_child_main import Job
from benchmark.harness.records import read_episodes
from benchmark.harness.runner import default_options, run_submission
from benchmark.harness.warm_up import WARM_UP_STEPS, has_own_kernels, python_code, warm_up_spec

DS = "usar-v1"

LIMIT_S = 1.0

FIRST_CALL_SLOW = '''\
"""{doc}"""

import time

from benchmark.api.policy import Action

_FIRST = [True]


class Stay:
    def act(self, obs):
        if _FIRST:  # the first decision in this process, as a compile would be
            _FIRST.clear()
            time.sleep({pause})
        return Action.stay()


def make_policy(ctx):
    return Stay()
'''

WITH_KERNELS = FIRST_CALL_SLOW.format(doc="Compiles numba kernels at its first call.", pause=1.5)
WITHOUT = FIRST_CALL_SLOW.format(doc="Slow at its first call, for no stated reason.", pause=1.5)


@pytest.mark.parametrize(("policy", "failed"), [(WITH_KERNELS, 0), (WITHOUT, 1)],
                         ids=["own kernels", "none"])  # fmt: skip
def test_a_run_compiles_own_kernels_before_the_first_timed_decision(
    tmp_path: Path, policy: str, failed: int
) -> None:
    folder = write_submission(tmp_path / "sub", policy)
    options = default_options(load_dataset(DS), maps=[0], limit=2, decision_timeout=LIMIT_S)
    summary = run_submission(folder, options, tmp_path / "run")
    assert summary.failed == failed
    errors = [line.error for line in read_episodes(tmp_path / "run")[0]]
    if failed:  # without a warm-up the first decision is timed, and stopped
        assert errors[0] is not None and f"no answer within {LIMIT_S:g} s" in errors[0]
    assert errors[failed:] == [None] * (len(errors) - failed)


def test_the_checks_child_warms_up_before_its_timed_episodes(tmp_path: Path) -> None:
    folder = write_submission(tmp_path / "sub", WITH_KERNELS)
    spec = load_dataset(DS).episode(load_dataset(DS).episode_keys("test")[0])
    job = Job(folder.resolve(), "policy:make_policy", (spec, spec), LIMIT_S)
    played = play_in_child(job, sandboxed=False)
    assert played.failure is None and played.entry is None
    assert [r.error for r in played.episodes] == [None, None]


def test_the_warm_up_episode_is_short_and_on_a_map_of_its_own() -> None:
    ds = load_dataset(DS)
    spec = ds.episode(ds.episode_keys("test")[0])
    warm = warm_up_spec(spec)
    assert warm.rules.t_max == min(spec.rules.t_max, WARM_UP_STEPS)
    assert warm.grid.shape == spec.grid.shape and warm.starts == spec.starts
    assert warm.sight is None and warm.label == "warm-up"
    for split in ("test", "train"):  # none of the dataset's maps
        for index in range(ds.split_size(split)):
            assert not np.array_equal(warm.grid, ds.map(split, index))
    assert np.array_equal(warm_up_spec(spec).grid, warm.grid)  # the same warm-up every time


def test_own_kernels_are_read_off_the_python_files_only(tmp_path: Path) -> None:
    folder = write_submission(tmp_path / "sub", WITHOUT, extra_files={"NOTES.md": "numba"})
    files = [Path("policy.py"), Path("NOTES.md")]
    assert not has_own_kernels(python_code(folder, files))
    (folder / "kernels.py").write_text("from numba import njit\n")
    assert has_own_kernels(python_code(folder, [*files, Path("kernels.py")]))
