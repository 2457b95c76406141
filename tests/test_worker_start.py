"""A forked worker starts warm: the parent loads numba's compiled kernels before the fork.

``executors.load_kernels`` runs in the parent of a worker pool; every kernel an episode then
uses must already be loaded, or each worker loads it again in its first episode. The check runs
in a fresh interpreter (a test process has loaded kernels long before) and counts each numba
dispatcher's loaded signatures. (Speed itself is measured by command, not here.)
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = """
import json, sys
from numba.core.dispatcher import Dispatcher
from benchmark.dataset import load_dataset
from benchmark.harness.episode_player import EpisodePlayer
from benchmark.harness.executors import load_kernels
from benchmark.harness.runner import default_options

def loaded():
    return {
        f"{name}.{attr}": len(value.signatures)
        for name, module in list(sys.modules.items()) if name.startswith("benchmark")
        for attr, value in vars(module).items() if isinstance(value, Dispatcher)
    }

ds = load_dataset("usar-v1")
keys = ds.episode_keys("test")
before = loaded()
load_kernels(ds, keys[0])
warm = loaded()
player = EpisodePlayer(ROOT / "baselines" / sys.argv[1], "policy:make_policy", ds,
                       default_options(ds))
for key in keys[:: len(keys) // 6]:  # every map size, condition and start the protocol has
    player.play(key)
print("LOADED " + json.dumps([before, warm, loaded()]))
"""


def _loaded_kernels(baseline: str) -> tuple[dict[str, int], dict[str, int], dict[str, int]]:
    """Signatures per kernel before :func:`load_kernels`, after it, and after episodes."""
    code = f"from pathlib import Path\nROOT = Path({str(ROOT)!r})\n" + textwrap.dedent(SCRIPT)
    run = subprocess.run(
        [sys.executable, "-c", code, baseline], cwd=ROOT, capture_output=True, text=True
    )
    lines = [line for line in run.stdout.splitlines() if line.startswith("LOADED ")]
    assert run.returncode == 0 and lines, run.stderr
    before, warm, after = json.loads(lines[0].removeprefix("LOADED "))
    return before, warm, after


def test_the_parent_loads_every_kernel_an_episode_uses_before_the_fork() -> None:
    before, warm, after = _loaded_kernels("nearest_frontier")
    assert not any(before.values()), before  # a fresh process: nothing loaded yet
    assert warm["benchmark.sim.kernels.free_components"] >= 1
    assert warm["benchmark.api.search.nearest_frontier"] >= 1
    # Episodes of Nearest Frontier (the simulator, routing and the planning helpers) load no
    # kernel that load_kernels left out.
    assert after == warm
