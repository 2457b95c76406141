"""Figures: every function writes a valid image, and the image depends on what it shows."""

from __future__ import annotations

import importlib.util
import math
import subprocess
import sys
from dataclasses import fields, replace
from pathlib import Path
from types import ModuleType

import matplotlib
import numpy as np
import pytest
from PIL import Image

from benchmark import render
from benchmark.api.protocol import USAR_CONDITIONS, Condition, Rules, corner_starts
from benchmark.harness.submission import load_submission
from benchmark.render.marks import frontier_cells
from benchmark.render.titles import EpisodeLabel
from benchmark.sim.episode import EpisodeResult, EpisodeSpec, run_episode
from benchmark.sim.extras import EpisodeExtras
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


# ------------------------------------------------------------------------------------ extras


@pytest.fixture(scope="module")
def talk(grid: np.ndarray) -> EpisodeResult:
    """Market under comm-80 with its extras: goals, messages and each robot's map per step."""
    spec = _spec(grid, USAR_CONDITIONS[1])
    factory = load_submission(ROOT / "baselines" / "market").factory
    result = run_episode(factory, spec, record_maps=True)
    assert result.error is None and result.extras is not None
    assert result.extras.received.any() and (result.extras.goals >= 0).any()
    return result


def _extras(result: EpisodeResult) -> EpisodeExtras:
    assert result.extras is not None
    return result.extras


def _upto(result: EpisodeResult, t: int) -> tuple[Trajectory, EpisodeExtras]:
    """The trajectory and extras as if the episode had ended at step ``t``."""
    traj, extras = result.trajectory, _extras(result)
    cut = {f.name: getattr(traj, f.name) for f in fields(traj)}
    cut = {k: v[: t + 1] if isinstance(v, np.ndarray) else v for k, v in cut.items()}
    first = np.where(extras.first_known <= t, extras.first_known, -1)
    return Trajectory(**cut), EpisodeExtras(
        extras.goals[: t + 1], extras.received[: t + 1], first.astype(np.int32)
    )


def _message_step(result: EpisodeResult) -> int:
    return int(np.flatnonzero(_extras(result).received.any(axis=(1, 2)))[0])


def test_episode_label_names_every_field() -> None:
    label = EpisodeLabel("market", "usar-v1", "test", 3, "comm-80", "bottom-right", 2)
    one, two = label.text(), label.text(lines=2)
    for field in ("market", "usar-v1 test map 3", "comm-80", "start bottom-right", "replicate 2"):
        assert field in one and field in two.replace("\n", " · ")
    assert "\n" not in one and len(two.splitlines()) == 2
    assert two.replace("\n", " · ") == one


def test_frontier_cells_are_known_free_cells_beside_unknown_ones() -> None:
    rng = np.random.default_rng(5)
    own = rng.choice(np.array([-1, 0, 1], dtype=np.int8), size=(9, 11))
    padded = np.pad(own, 1, constant_values=0)  # outside the map is not unknown
    beside = np.zeros(own.shape, dtype=bool)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            beside |= padded[1 + dr : 10 + dr, 1 + dc : 12 + dc] == -1
    assert np.array_equal(frontier_cells(own), (own == 0) & beside)


def test_episode_png_draws_frontiers_goals_and_messages(
    grid: np.ndarray, talk: EpisodeResult, tmp_path: Path
) -> None:
    extras = _extras(talk)

    def draw(name: str, **kwargs: object) -> np.ndarray:
        options: dict = {"extras": extras, "robot_maps": False, **kwargs}
        render.save_episode_png(grid, talk.trajectory, tmp_path / name, title="t", **options)
        return _pixels(tmp_path / name)

    full = draw("full.png")
    no_goals = replace(extras, goals=np.full_like(extras.goals, -1))
    no_messages = replace(extras, received=np.zeros_like(extras.received))
    for name, other in [
        ("frontiers", draw("a.png", frontiers=False)),
        ("goals", draw("b.png", extras=no_goals)),
        ("messages", draw("c.png", extras=no_messages)),
    ]:
        assert other.shape == full.shape, name
        assert np.any(other != full), name


def test_episode_png_takes_robot_maps_from_extras_or_leaves_them_out(
    grid: np.ndarray, talk: EpisodeResult, tmp_path: Path
) -> None:
    traj, extras = talk.trajectory, _extras(talk)
    render.save_episode_png(grid, traj, tmp_path / "maps.png", extras=extras)
    render.save_episode_png(
        grid, traj, tmp_path / "given.png", local_maps=talk.final_maps, extras=extras
    )
    render.save_episode_png(grid, traj, tmp_path / "team.png", extras=extras, robot_maps=False)
    maps, given = _pixels(tmp_path / "maps.png"), _pixels(tmp_path / "given.png")
    assert np.array_equal(maps, given)  # the extras' last maps are the final maps
    with Image.open(tmp_path / "team.png") as team:
        assert team.size[0] == maps.shape[1] and maps.shape[0] > team.size[1] * 1.2
    # A robot's panel shows its own map: another map for robot 1 changes the picture.
    other = replace(extras, first_known=extras.first_known.copy())
    other.first_known[1] = -1
    render.save_episode_png(grid, traj, tmp_path / "blind.png", extras=other)
    assert np.any(_pixels(tmp_path / "blind.png") != maps)


def test_episode_figures_refuse_extras_of_another_episode(
    grid: np.ndarray, talk: EpisodeResult, walk: Trajectory, tmp_path: Path
) -> None:
    extras = _extras(talk)
    with pytest.raises(ValueError, match=r"extras\.goals"):
        render.save_episode_png(grid, walk, tmp_path / "bad.png", extras=extras)
    narrow = replace(extras, first_known=extras.first_known[:, :, :-1])
    with pytest.raises(ValueError, match=r"extras\.first_known"):
        render.save_episode_gif(grid, talk.trajectory, tmp_path / "bad.gif", extras=narrow)
    with pytest.raises(ValueError, match="robot_maps needs"):
        render.save_episode_gif(grid, talk.trajectory, tmp_path / "bad.gif", robot_maps=True)


def test_gif_draws_frontiers_goals_and_messages(
    grid: np.ndarray, talk: EpisodeResult, tmp_path: Path
) -> None:
    """At a step where a message crossed a link, each mark changes the frame."""
    traj, extras = _upto(talk, _message_step(talk))

    def frame(name: str, **kwargs: object) -> np.ndarray:
        options: dict = {"extras": extras, "max_frames": 1, **kwargs}
        render.save_episode_gif(grid, traj, tmp_path / name, **options)
        return _pixels(tmp_path / name)

    full = frame("full.gif")
    no_goals = replace(extras, goals=np.full_like(extras.goals, -1))
    no_messages = replace(extras, received=np.zeros_like(extras.received))
    for name, other in [
        ("frontiers", frame("a.gif", frontiers=False)),
        ("goals", frame("b.gif", extras=no_goals)),
        ("messages", frame("c.gif", extras=no_messages)),
    ]:
        assert other.shape == full.shape, name
        assert np.abs(other - full).sum(axis=-1).astype(bool).sum() > 10, name
    assert frame("d.gif", title="market · usar-v1\ncomm-80").shape[0] > full.shape[0]


def test_gif_known_area_from_extras_is_the_recorded_one(
    grid: np.ndarray, talk: EpisodeResult, tmp_path: Path
) -> None:
    traj, extras = talk.trajectory, _extras(talk)
    render.save_episode_gif(grid, traj, tmp_path / "a.gif", max_frames=4, extras=extras)
    render.save_episode_gif(
        grid, traj, tmp_path / "b.gif", max_frames=4, extras=extras, known_frames=talk.known_frames
    )
    for k in range(4):
        assert np.array_equal(_pixels(tmp_path / "a.gif", k), _pixels(tmp_path / "b.gif", k))


def test_gif_robot_maps_add_a_panel_per_robot(
    grid: np.ndarray, talk: EpisodeResult, tmp_path: Path
) -> None:
    traj, extras = talk.trajectory, _extras(talk)
    render.save_episode_gif(grid, traj, tmp_path / "team.gif", max_frames=3, extras=extras)
    render.save_episode_gif(
        grid, traj, tmp_path / "maps.gif", max_frames=3, extras=extras, robot_maps=True
    )
    team, maps = _pixels(tmp_path / "team.gif", 1), _pixels(tmp_path / "maps.gif", 1)
    assert maps.shape[0] == team.shape[0] and maps.shape[1] > team.shape[1] * 1.15
    with Image.open(tmp_path / "maps.gif") as im:
        assert im.n_frames == 3
    # The panels follow each robot's own map, frame by frame.
    other = replace(extras, first_known=extras.first_known.copy())
    other.first_known[2] = -1
    render.save_episode_gif(
        grid, traj, tmp_path / "blind.gif", max_frames=3, extras=other, robot_maps=True
    )
    blind = _pixels(tmp_path / "blind.gif", 1)
    right = team.shape[1]  # the panels lie right of the team's map
    assert np.any(blind[:, right:] != maps[:, right:])
