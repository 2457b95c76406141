"""The ``egocentric`` observation format (benchmark/envs/egocentric.py): its planes on hand-made
maps, against a plain reimplementation of its definition on real steps of every map size, and
the same space on every track."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.api.policy import Action
from benchmark.dataset import DatasetError, list_datasets, load_dataset
from benchmark.envs import egocentric
from benchmark.envs.egocentric import EGOCENTRIC_CHANNELS, RADIUS, SIDE
from benchmark.envs.exploration import ExplorationEnv
from benchmark.envs.team_batch import TeamBatch
from benchmark.sim.schedule import EpisodeKey
from benchmark.sim.world import World

PLANE = {name: i for i, name in enumerate(EGOCENTRIC_CHANNELS)}
OUTSIDE = 2  # the reference's marker for cells off the map
FRESH = 1 << 30  # a training replicate, never a frozen one


def _team(local: np.ndarray, positions: list, mates: list, seen_at: list) -> TeamBatch:
    """One episode's batch of robots that all hold the map ``local``."""
    n = len(positions)
    return TeamBatch(
        np.ones(1, dtype=np.int64),
        np.broadcast_to(local.astype(np.int8), (1, n, *local.shape)).copy(),
        np.array([positions], dtype=np.int64),
        np.array([mates], dtype=np.int64),
        np.array([seen_at], dtype=np.int64),
        np.zeros((1, n), dtype=bool),
    )


def test_a_map_twice_the_image_pools_two_by_two_blocks() -> None:
    local = np.full((2 * SIDE, 2 * SIDE), -1)
    local[0, 0], local[0, 1] = 0, 1
    mates = [[[40, 41], [73, 0], [-1, -1]], [[0, 0]] * 3, [[0, 0]] * 3]
    team = _team(local, [[40, 41], [0, 0], [0, 0]], mates, [[5, 3, -1], [0] * 3, [0] * 3])
    image = egocentric.encode(team)[0, 0]
    assert image.shape == (len(EGOCENTRIC_CHANNELS), SIDE, SIDE) and image.dtype == np.float32
    assert image[PLANE["map_free"], 0, 0] == 0.25 and image[PLANE["map_obstacle"], 0, 0] == 0.25
    assert image[PLANE["map_unknown"], 0, 0] == 0.5
    assert (image[PLANE["map_unknown"]] == 1).sum() == SIDE * SIDE - 1
    assert np.argwhere(image[PLANE["map_own_cell"]]).tolist() == [[20, 20]]
    # Robot 1 was met, at (73, 0), outside the window; robot 2 never (its (-1, -1) nowhere).
    assert np.argwhere(image[PLANE["map_teammates"]]).tolist() == [[36, 0]]
    assert not image[PLANE["near_teammates"]].any() and not image[PLANE["near_outside"]].any()
    assert np.all(image[PLANE["row"]] == np.float32(40 / 73))
    assert np.all(image[PLANE["col"]] == np.float32(41 / 73))


def test_a_small_map_is_scaled_up_and_off_the_map_is_outside_and_obstacle() -> None:
    rng = np.random.default_rng(0)
    local = rng.integers(-1, 2, size=(10, 10))
    mates = [[[0, 0], [3, 4], [9, 9]]] + [[[0, 0]] * 3] * 2
    team = _team(local, [[0, 0], [5, 5], [5, 5]], mates, [[1, 1, 1], [1] * 3, [1] * 3])
    image = egocentric.encode(team)[0, 0]
    near = image[: PLANE["near_teammates"]]
    inside = np.zeros((SIDE, SIDE), dtype=bool)
    inside[RADIUS : RADIUS + 10, RADIUS : RADIUS + 10] = True  # the robot at the map's corner
    np.testing.assert_array_equal(near[PLANE["near_outside"]], ~inside)
    np.testing.assert_array_equal(near[PLANE["near_obstacle"]][~inside], 1)
    window = near[:3, RADIUS : RADIUS + 10, RADIUS : RADIUS + 10]
    np.testing.assert_array_equal(window, [local == 0, local == 1, local == -1])
    assert np.argwhere(image[PLANE["near_teammates"]]).tolist() == [[21, 22], [27, 27]]
    nearest = local[np.ix_(np.arange(SIDE) * 10 // SIDE, np.arange(SIDE) * 10 // SIDE)]
    np.testing.assert_array_equal(image[PLANE["map_free"]], nearest == 0)
    np.testing.assert_array_equal(image[PLANE["map_unknown"]], nearest == -1)
    # Cell (0, 0) is blocks 0..3 on each axis (3 * 10 // 37 = 0, 4 * 10 // 37 = 1).
    assert image[PLANE["map_own_cell"]].sum() == 16 and image[PLANE["map_own_cell"], 3, 3] == 1
    assert image[PLANE["row"]].max() == 0


def _blocks(length: int, side: int) -> list[range]:
    """The definition's blocks: b covers b * L // S up to the next block's start (or one cell)."""
    starts = [b * length // side for b in range(side + 1)]
    return [range(starts[b], max(starts[b + 1], starts[b] + 1)) for b in range(side)]


def _reference(local: np.ndarray, i: int, position, mates, seen_at, radius: int) -> np.ndarray:
    """One robot's egocentric planes from the format's definition, one block at a time."""
    h, w = local.shape
    side = 2 * radius + 1
    out = np.zeros((len(EGOCENTRIC_CHANNELS), side, side))
    padded = np.full((h + 2 * radius, w + 2 * radius), OUTSIDE)
    padded[radius : radius + h, radius : radius + w] = local
    r, c = position
    window = padded[r : r + side, c : c + side]
    out[0], out[2], out[3] = window == 0, window == -1, window == OUTSIDE
    out[1] = (window == 1) | (window == OUTSIDE)
    rows, cols = _blocks(h, side), _blocks(w, side)
    for a, b in np.ndindex(side, side):
        block = local[np.ix_(rows[a], cols[b])]
        out[5:8, a, b] = (block == 0).mean(), (block == 1).mean(), (block == -1).mean()
        out[8, a, b] = r in rows[a] and c in cols[b]
        for j, (mr, mc) in enumerate(mates):
            if j != i and seen_at[j] >= 0:
                out[9, a, b] = out[9, a, b] or (mr in rows[a] and mc in cols[b])
    for j, (mr, mc) in enumerate(mates):
        if j != i and seen_at[j] >= 0 and max(abs(mr - r), abs(mc - c)) <= radius:
            out[4, mr - r + radius, mc - c + radius] = 1
    out[10], out[11] = r / (h - 1), c / (w - 1)
    return out


def _world_team(dataset: str, map_index: int, steps: int, seed: int) -> TeamBatch:
    """A real team on a dataset's training map after ``steps`` random moves."""
    ds = load_dataset(dataset)
    spec = ds.episode(EpisodeKey("train", map_index, 0, 0, FRESH), fresh=True)
    world = World(spec.grid, spec.starts, spec.rules, spec.schedule(), spec.sight)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        world.play([Action(int(m)) for m in rng.integers(0, 9, 3)], [None] * 3)
    return TeamBatch.of(world.observe_team())


@pytest.mark.parametrize(
    ("dataset", "map_index", "radius"),
    [("usar-v1", 0, RADIUS), ("floorplan-v1", 1, RADIUS), ("large-v1", 0, RADIUS),
     ("large-v1", 2, RADIUS), ("usar-v1", 3, 5), ("floorplan-v1", 2, 7)],
)  # fmt: skip
def test_every_plane_is_its_definition_on_real_maps_of_every_size(
    dataset: str, map_index: int, radius: int
) -> None:
    """20x20 (scaled up), 40x40 (blocks of 1 and 2 cells), 100x100 and 200x200 maps; smaller
    windows pool a 20x20 map too."""
    team = _world_team(dataset, map_index, steps=40, seed=map_index)
    chw, hwc = egocentric.encode(team, "chw", radius), egocentric.encode(team, "hwc", radius)
    for i in range(3):
        expected = _reference(
            team.local_maps[0, i], i, team.positions[0, i], team.teammate_positions[0, i],
            team.teammate_seen_at[0, i], radius,
        )  # fmt: skip
        np.testing.assert_allclose(chw[0, i], expected, rtol=1e-6, atol=1e-7, err_msg=f"{i}")
        np.testing.assert_array_equal(hwc[0, i], np.floor(expected * 255 + 0.5).transpose(1, 2, 0))
    assert chw[0, :, PLANE["map_free"]].any() and chw[0, :, PLANE["near_unknown"]].any()


def test_every_track_gives_the_same_observation_and_state_spaces() -> None:
    """One network for every track: the environment's spaces are the same on every dataset,
    large-v1's (100x100 and 200x200 maps in one environment) included."""
    spaces = {}
    for name in list_datasets():
        env = ExplorationEnv(name, observation_format="egocentric", image_layout="hwc")
        obs, _ = env.reset(seed=0)
        assert env.observation_space("robot_0").contains(obs["robot_0"])
        spaces[name] = (env.observation_space("robot_0"), env.state_space)
    assert len(spaces) >= 5 and "large-v1" in spaces
    assert all(pair == (egocentric.space("hwc"), egocentric.state_space(3, "hwc"))
               for pair in spaces.values())  # fmt: skip
    assert spaces["usar-v1"][0].shape == (SIDE, SIDE, len(EGOCENTRIC_CHANNELS))


def test_the_radius_sets_the_image_and_bad_radii_are_refused_by_name() -> None:
    env = ExplorationEnv("usar-v1", observation_format="egocentric", egocentric_radius=8)
    obs, _ = env.reset(seed=1)
    assert obs["robot_0"].shape == env.observation_space("robot_0").shape == (12, 17, 17)
    assert env.state().shape == env.state_space.shape == (36, 17, 17)
    for bad in (0, -3, 2.5, True, "8"):
        with pytest.raises(ValueError, match=f"egocentric_radius must be a positive number of "
                           f"cells: {bad!r}"):  # fmt: skip
            ExplorationEnv("usar-v1", observation_format="egocentric", egocentric_radius=bad)
    with pytest.raises(
        ValueError, match="egocentric_radius applies to observation_format 'egocentric', not 'flat'"
    ):
        ExplorationEnv("usar-v1", observation_format="flat", egocentric_radius=8)


def test_one_egocentric_env_plays_maps_of_every_size_in_one_space() -> None:
    """large-v1 mixes 100x100 and 200x200 maps: only a format whose spaces fit every size
    takes it, and its observations of both lie in the space usar-v1's have too."""
    from benchmark.envs.batched import BatchedExplorationEnv

    env = ExplorationEnv("large-v1", observation_format="egocentric", max_cycles=3)
    small = ExplorationEnv("usar-v1", observation_format="egocentric")
    space = env.observation_space("robot_0")
    assert space == small.observation_space("robot_0")
    assert env.state_space == small.state_space
    shapes = set()
    for index in range(env.ds.split_size("train")):
        obs, _ = env.reset(seed=index, options={"map": index})
        shapes.add(env.shape)
        assert all(space.contains(o) for o in obs.values())
        obs, *_ = env.step(dict.fromkeys(env.agents, 1))
        assert all(space.contains(o) for o in obs.values())
        assert env.state() in env.state_space
    assert len(shapes) > 1
    with pytest.raises(DatasetError, match=r"needs maps of one shape in observation_format 'flat'"):
        ExplorationEnv("large-v1", observation_format="flat")
    with pytest.raises(DatasetError, match=r"BatchedExplorationEnv needs maps of one shape"):
        BatchedExplorationEnv(2, "large-v1", observation_format="egocentric")
