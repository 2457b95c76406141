"""Figures: every function writes a valid image, and the image depends on what it shows."""

from __future__ import annotations

import importlib.util
import math
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import matplotlib
import numpy as np
import pytest
from PIL import Image

from benchmark import render
from benchmark.api.protocol import USAR_CONDITIONS, Condition, Rules, corner_starts
from benchmark.sim.episode import EpisodeSpec, run_episode
from benchmark.sim.maps import explorable_mask, generate_cluttered
from benchmark.sim.metrics import step_distances
from benchmark.sim.schedule import EpisodeKey, make_schedule
from benchmark.sim.trajectory import Trajectory
from benchmark.sim.world import World

ROOT = Path(__file__).resolve().parents[1]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
GIF_SIGNATURES = (b"GIF87a", b"GIF89a")
ODD_TITLES = [
    "cost $5 and $",  # unbalanced mathtext
    r"$\frac{1}{0$ \alpha \n {braces} %d %s",
    "ünïcödé → ✓ · 20×20 · 中文",
    "two\nlines",
    "",
    "   ",
]


def _baseline(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        f"render_test_{name}", ROOT / "baselines" / name / "policy.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _spec(grid: np.ndarray, condition: Condition) -> EpisodeSpec:
    h, w = grid.shape
    rules = Rules()
    key = EpisodeKey("test", 0, 0, 0, 0)
    return EpisodeSpec(
        grid,
        corner_starts(h, w, "top-left"),
        rules,
        condition,
        key.schedule_seed(7),
        tuple(key.policy_seed(7, i) for i in range(rules.n_robots)),
    )


@pytest.fixture(scope="module")
def grid() -> np.ndarray:
    rng = np.random.default_rng(1)
    starts = corner_starts(20, 20, "top-left")
    g, _, _ = generate_cluttered(rng, (20, 20), (0.3, 0.4), starts)
    return g


@pytest.fixture(scope="module")
def frontier(grid: np.ndarray) -> Trajectory:
    result = run_episode(_baseline("nearest_frontier").make_policy, _spec(grid, USAR_CONDITIONS[1]))
    assert result.error is None
    return result.trajectory


@pytest.fixture(scope="module")
def walk(grid: np.ndarray) -> Trajectory:
    """A random walk: a different trajectory on the same map, and one that runs all 300 steps."""
    result = run_episode(_baseline("random_walk").make_policy, _spec(grid, USAR_CONDITIONS[1]))
    assert result.error is None
    return result.trajectory


def _pixels(path: Path, frame: int = 0) -> np.ndarray:
    with Image.open(path) as im:
        im.seek(frame)
        return np.asarray(im.convert("RGB"), dtype=np.int16)


def _own_maps(grid: np.ndarray, traj: Trajectory) -> np.ndarray:
    """Stand-in local maps: what each robot alone had in sight, as -1 / 0 / 1."""
    maps = []
    for i in range(traj.n_robots):
        seen = render.first_seen_steps(grid, traj.positions[:, i : i + 1]) >= 0
        maps.append(np.where(seen, grid, -1))
    return np.array(maps, dtype=np.int8)


# ------------------------------------------------------------------------------------ helpers


@pytest.mark.parametrize("n_steps", [1, 2, 7, 96, 150, 151, 301, 2001])
@pytest.mark.parametrize("max_frames", [1, 2, 10, 150])
def test_frame_steps_spread_evenly_and_keep_the_last(n_steps: int, max_frames: int) -> None:
    steps = render.frame_steps(n_steps, max_frames)
    assert steps[-1] == n_steps - 1
    assert len(steps) == min(n_steps, max_frames)
    assert np.all(np.diff(steps) > 0) and steps[0] >= 0
    if max_frames > 1:
        assert steps[0] == 0


def test_frame_steps_rejects_nonsense() -> None:
    with pytest.raises(ValueError, match="max_frames"):
        render.frame_steps(10, 0)
    with pytest.raises(ValueError, match="at least one step"):
        render.frame_steps(0, 10)


def test_step_distances_count_cardinal_diagonal_and_stay() -> None:
    positions = np.array([[[0, 0]], [[0, 1]], [[1, 2]], [[1, 2]], [[0, 2]]], dtype=np.int16)
    d = step_distances(positions)
    assert d.shape == (5, 1)
    assert d[:, 0] == pytest.approx([0.0, 1.0, math.sqrt(2.0), 0.0, 1.0])


def test_line_of_sight_replay_is_exact_without_scan_failures(grid: np.ndarray) -> None:
    """With p_scan = 0 the replayed known area is the team's, step by step."""
    no_scan = Condition("no-scan-failure", p_comm=0.2, p_scan=0.0)
    traj = run_episode(_baseline("nearest_frontier").make_policy, _spec(grid, no_scan)).trajectory
    seen = render.first_seen_steps(grid, traj.positions)
    expl = explorable_mask(grid)
    counts = [int((expl & (seen >= 0) & (seen <= t)).sum()) for t in range(len(traj.known))]
    assert counts == traj.known.tolist()


def test_line_of_sight_replay_covers_what_the_team_recorded(
    grid: np.ndarray, frontier: Trajectory
) -> None:
    """Scan failures only remove cells, so the replay is a superset at every step."""
    seen = render.first_seen_steps(grid, frontier.positions)
    expl = explorable_mask(grid)
    steps = len(frontier.known)
    counts = np.array([(expl & (seen >= 0) & (seen <= t)).sum() for t in range(steps)])
    assert np.all(counts >= frontier.known)


# ------------------------------------------------------------------------------------ map


def test_map_png_is_a_png_at_print_resolution(grid: np.ndarray, tmp_path: Path) -> None:
    path = tmp_path / "map.png"
    render.save_map_png(grid, path, title="usar-v1 test map 0")
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    with Image.open(path) as im:
        assert im.format == "PNG"
        assert min(im.size) >= 600
        assert im.info["dpi"][0] >= 150


def test_map_png_depends_on_the_map(grid: np.ndarray, tmp_path: Path) -> None:
    other = grid.copy()
    r, c = np.argwhere(other == 1)[0]
    other[r, c] = 0
    render.save_map_png(grid, tmp_path / "a.png")
    render.save_map_png(other, tmp_path / "b.png")
    a, b = _pixels(tmp_path / "a.png"), _pixels(tmp_path / "b.png")
    assert a.shape == b.shape
    assert np.any(a != b)


def test_map_png_takes_a_large_non_square_map(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    g, _, _ = generate_cluttered(rng, (60, 90), (0.2, 0.25), corner_starts(60, 90, "top-left"))
    path = tmp_path / "wide.png"
    render.save_map_png(g, path)
    with Image.open(path) as im:
        assert im.size[0] > im.size[1]


# ------------------------------------------------------------------------------------ episode


@pytest.fixture(scope="module")
def episode_png(grid: np.ndarray, frontier: Trajectory, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("episode") / "frontier.png"
    render.save_episode_png(grid, frontier, path, title="same title")
    return path


def test_episode_png_is_a_png(episode_png: Path) -> None:
    assert episode_png.read_bytes()[:8] == PNG_SIGNATURE
    with Image.open(episode_png) as im:
        assert im.format == "PNG"
        assert im.size[0] >= 1500
        assert im.info["dpi"][0] >= 150


def test_episode_png_depends_on_the_trajectory(
    grid: np.ndarray, walk: Trajectory, episode_png: Path, tmp_path: Path
) -> None:
    render.save_episode_png(grid, walk, tmp_path / "walk.png", title="same title")
    a, b = _pixels(episode_png), _pixels(tmp_path / "walk.png")
    assert a.shape == b.shape
    assert np.abs(a - b).sum(axis=-1).astype(bool).mean() > 0.01


def test_episode_png_adds_a_panel_per_local_map(
    grid: np.ndarray, frontier: Trajectory, episode_png: Path, tmp_path: Path
) -> None:
    maps = _own_maps(grid, frontier)
    render.save_episode_png(grid, frontier, tmp_path / "maps.png", local_maps=maps)
    with Image.open(episode_png) as plain, Image.open(tmp_path / "maps.png") as full:
        assert full.size[0] == plain.size[0]
        assert full.size[1] > plain.size[1] * 1.2
    with pytest.raises(ValueError, match="local_maps"):
        render.save_episode_png(grid, frontier, tmp_path / "bad.png", local_maps=maps[:2])


def test_episode_of_a_single_step_renders(grid: np.ndarray, tmp_path: Path) -> None:
    """Step 0 only (placement): one point per curve, one frame."""
    rules = Rules()
    spec = _spec(grid, USAR_CONDITIONS[0])
    world = World(
        grid, spec.starts, rules, make_schedule(spec.schedule_seed, rules, spec.condition)
    )
    traj = world.trajectory()
    assert len(traj.known) == 1
    render.save_episode_png(grid, traj, tmp_path / "one.png")
    render.save_episode_gif(grid, traj, tmp_path / "one.gif")
    with Image.open(tmp_path / "one.gif") as im:
        assert im.n_frames == 1


def test_positions_outside_the_map_are_refused(grid: np.ndarray, frontier: Trajectory) -> None:
    with pytest.raises(ValueError, match="outside"):
        render.save_episode_png(grid[:5, :5], frontier, Path("never-written.png"))


@pytest.mark.filterwarnings("ignore:Glyph.*missing from font")
@pytest.mark.parametrize("title", ODD_TITLES)
def test_odd_titles_are_drawn_literally(grid: np.ndarray, tmp_path: Path, title: str) -> None:
    render.save_map_png(grid, tmp_path / "map.png", title=title)
    assert (tmp_path / "map.png").read_bytes()[:8] == PNG_SIGNATURE


@pytest.mark.filterwarnings("ignore:Glyph.*missing from font")
def test_odd_titles_are_drawn_literally_over_episodes(
    grid: np.ndarray, frontier: Trajectory, tmp_path: Path
) -> None:
    render.save_episode_png(grid, frontier, tmp_path / "episode.png", title=" | ".join(ODD_TITLES))
    assert (tmp_path / "episode.png").read_bytes()[:8] == PNG_SIGNATURE


# ------------------------------------------------------------------------------------ replay


def test_gif_has_the_chosen_frames_ending_on_the_last_step(
    grid: np.ndarray, frontier: Trajectory, tmp_path: Path
) -> None:
    path = tmp_path / "replay.gif"
    render.save_episode_gif(grid, frontier, path, fps=10, max_frames=12)
    assert path.read_bytes()[:6] in GIF_SIGNATURES
    expected = render.frame_steps(len(frontier.known), 12)
    with Image.open(path) as im:
        assert im.format == "GIF"
        assert im.n_frames == len(expected) <= 12
        assert im.info.get("loop") == 0
    # The last frame is the last step: nearly the picture of a replay of that step alone (the
    # palettes differ a little at antialiased edges), much nearer than the frame before it.
    render.save_episode_gif(grid, frontier, tmp_path / "last.gif", max_frames=1)
    alone = _pixels(tmp_path / "last.gif")
    last = np.abs(_pixels(path, len(expected) - 1) - alone).mean()
    before = np.abs(_pixels(path, len(expected) - 2) - alone).mean()
    assert last < 1.0
    assert last < before / 4


def test_gif_depends_on_the_trajectory(
    grid: np.ndarray, frontier: Trajectory, walk: Trajectory, tmp_path: Path
) -> None:
    render.save_episode_gif(grid, frontier, tmp_path / "a.gif", max_frames=3)
    render.save_episode_gif(grid, walk, tmp_path / "b.gif", max_frames=3)
    a, b = _pixels(tmp_path / "a.gif", 2), _pixels(tmp_path / "b.gif", 2)
    assert np.abs(a - b).sum(axis=-1).astype(bool).mean() > 0.01


def test_gif_shows_known_frames_when_given(
    grid: np.ndarray, frontier: Trajectory, tmp_path: Path
) -> None:
    s, (h, w) = len(frontier.known), grid.shape
    render.save_episode_gif(
        grid, frontier, tmp_path / "none.gif", max_frames=1, known_frames=np.zeros((s, h, w), bool)
    )
    render.save_episode_gif(
        grid, frontier, tmp_path / "all.gif", max_frames=1, known_frames=np.ones((s, h, w), bool)
    )
    none, everything = _pixels(tmp_path / "none.gif"), _pixels(tmp_path / "all.gif")
    assert np.abs(none - everything).sum(axis=-1).astype(bool).mean() > 0.1
    with pytest.raises(ValueError, match="known_frames"):
        render.save_episode_gif(
            grid, frontier, tmp_path / "bad.gif", known_frames=np.ones((s - 1, h, w), bool)
        )


def test_gif_of_a_full_length_episode_stays_small(
    grid: np.ndarray, walk: Trajectory, tmp_path: Path
) -> None:
    assert len(walk.known) == Rules().t_max + 1  # a random walk does not finish in 300 steps
    path = tmp_path / "walk.gif"
    render.save_episode_gif(grid, walk, path)
    with Image.open(path) as im:
        assert im.n_frames == 150
    assert path.stat().st_size < 3_000_000


# ------------------------------------------------------------------------------------ state


def test_rendering_leaves_matplotlib_settings_alone(
    grid: np.ndarray, frontier: Trajectory, tmp_path: Path
) -> None:
    before = dict(matplotlib.rcParams)
    backend = matplotlib.get_backend()
    render.save_map_png(grid, tmp_path / "map.png")
    render.save_episode_gif(grid, frontier, tmp_path / "replay.gif", max_frames=2)
    assert dict(matplotlib.rcParams) == before
    assert matplotlib.get_backend() == backend


def test_rendering_never_imports_pyplot(tmp_path: Path) -> None:
    code = (
        "import sys\nfrom pathlib import Path\nimport numpy as np\n"
        "from benchmark.render import save_map_png\n"
        f"save_map_png(np.zeros((4, 4), dtype=np.int8), Path({str(tmp_path / 'm.png')!r}))\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot was imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
