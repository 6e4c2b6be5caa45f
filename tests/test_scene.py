"""Floor plans, the navigation graph and the embedded scene families."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from sb3_davnav.datasets import embedded
from sb3_davnav.datasets.embedded import FAMILIES, floorplan_from_arrays, floorplan_to_arrays, load_scene
from sb3_davnav.world.floorplan import FloorPlan, Room, generate_floorplan
from sb3_davnav.world.scene import Scene


@pytest.fixture(autouse=True)
def _private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SB3_DAVNAV_CACHE", str(tmp_path / "cache"))
    embedded._SCENES.clear()
    yield
    embedded._SCENES.clear()


def _plans_equal(a: FloorPlan, b: FloorPlan) -> bool:
    return (
        a.rooms == b.rooms
        and a.doorways == b.doorways
        and a.furniture == b.furniture
        and np.array_equal(a.walls, b.walls)
        and np.array_equal(a.wall_rooms, b.wall_rooms)
        and a.ceiling_height == b.ceiling_height
    )


def test_same_seed_same_plan_bit_for_bit_and_different_seeds_differ():
    params = FAMILIES["replica_like"].params
    a, b = generate_floorplan(params, 7), generate_floorplan(params, 7)
    assert _plans_equal(a, b)
    assert a.walls.tobytes() == b.walls.tobytes()
    c = generate_floorplan(params, 8)
    assert not _plans_equal(a, c)


def test_scene_is_deterministic_across_builds():
    a = load_scene("replica_like", "train", 3, use_cache=False)
    b = load_scene("replica_like", "train", 3, use_cache=False)
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.neighbors, b.neighbors)


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_every_split_builds_within_the_family_ranges(family):
    fam = FAMILIES[family]
    lo, hi = fam.params.min_area, fam.params.max_area
    for split, count in fam.splits.items():
        for index in range(count):
            scene = load_scene(family, split, index)
            assert lo - 1e-9 <= scene.plan.area <= hi + 1e-9
            assert scene.grid_size == fam.grid_size
            assert scene.sample_rate == fam.sample_rate
            # Nodes: at most one per grid cell of floor, and most of the floor is walkable.
            cells = scene.plan.area / fam.grid_size**2
            assert 0.4 * cells <= scene.num_nodes <= cells
            assert scene.family == family and scene.split == split and scene.index == index


def test_split_sizes_mirror_the_thesis_datasets():
    assert FAMILIES["replica_like"].splits == {"train": 9, "val": 4, "test": 5}
    assert FAMILIES["mp3d_like"].splits == {"train": 59, "val": 10, "test": 12}
    assert FAMILIES["replica_like"].grid_size == 0.5 and FAMILIES["mp3d_like"].grid_size == 1.0
    assert FAMILIES["replica_like"].sample_rate == 44100 and FAMILIES["mp3d_like"].sample_rate == 16000


def test_furniture_covers_the_three_height_bands_across_a_family():
    heights = np.concatenate(
        [load_scene("replica_like", "train", i).plan.furniture_array()[:, 4] for i in range(9)]
    )
    assert (heights < 0.5).any()
    assert ((heights > 0.5) & (heights < 2.0)).any()
    assert (heights > 2.0).any()


def _bfs(scene: Scene, source: int) -> np.ndarray:
    dist = -np.ones(scene.num_nodes, dtype=int)
    dist[source] = 0
    queue = deque([source])
    while queue:
        node = queue.popleft()
        for nb in scene.neighbors[node]:
            if nb >= 0 and dist[nb] < 0:
                dist[nb] = dist[node] + 1
                queue.append(nb)
    return dist


def test_graph_is_connected_symmetric_and_geodesics_match_an_independent_bfs():
    scene = load_scene("replica_like", "val", 1)
    opposite = [2, 3, 0, 1]
    for node in range(scene.num_nodes):
        for h, nb in enumerate(scene.neighbors[node]):
            if nb >= 0:
                assert scene.neighbors[nb, opposite[h]] == node
                step = scene.positions[nb] - scene.positions[node]
                assert np.isclose(np.hypot(*step), scene.grid_size)
    rng = np.random.default_rng(0)
    for source in rng.integers(0, scene.num_nodes, 5):
        dist = _bfs(scene, int(source))
        assert (dist >= 0).all(), "largest connected component only"
        for target in rng.integers(0, scene.num_nodes, 20):
            assert scene.geodesic_distance(int(source), int(target)) == dist[target] * scene.grid_size
            path = scene.shortest_path(int(source), int(target))
            assert len(path) == dist[target] + 1 and path[0] == source and path[-1] == target


def test_edges_never_cross_walls_or_furniture():
    scene = load_scene("replica_like", "train", 0)
    plan = scene.plan
    for node in range(scene.num_nodes):
        for h in (0, 1):
            nb = scene.neighbors[node, h]
            if nb < 0:
                continue
            (ax, ay), (bx, by) = scene.positions[node], scene.positions[nb]
            for x0, y0, x1, y1 in plan.walls:
                if h == 0 and x0 == x1:  # an east move crossing a north-south wall
                    assert not (ax < x0 < bx and min(y0, y1) <= ay <= max(y0, y1))
                if h == 1 and y0 == y1:
                    assert not (ay < y0 < by and min(x0, x1) <= ax <= max(x0, x1))
            for f in plan.furniture:
                for t in np.linspace(0, 1, 11):
                    px, py = ax + t * (bx - ax), ay + t * (by - ay)
                    assert not (f.x0 - 0.1 < px < f.x1 + 0.1 and f.y0 - 0.1 < py < f.y1 + 0.1)


def test_headings_and_forward_neighbor_follow_the_conventions():
    plan = FloorPlan(
        rooms=(Room(0.0, 0.0, 2.0, 1.0),),
        walls=np.array([[0, 0, 2, 0], [2, 0, 2, 1], [0, 1, 2, 1], [0, 0, 0, 1]], dtype=float),
        wall_rooms=np.zeros((0, 2), dtype=np.int64),
        doorways=(),
        furniture=(),
        ceiling_height=2.5,
        width=2.0,
        length=1.0,
    )
    scene = Scene(plan, grid_size=0.5, sample_rate=16000)
    start = scene.node_at(0.25, 0.25)
    east = scene.forward_neighbor(start, 0)
    north = scene.forward_neighbor(start, 90)
    assert np.allclose(scene.positions[east], [0.75, 0.25])
    assert np.allclose(scene.positions[north], [0.25, 0.75])
    assert scene.forward_neighbor(start, 180) is None  # the west wall
    assert scene.forward_neighbor(start, 270) is None
    assert scene.forward_neighbor(start, -90) is None  # -90 == 270
    with pytest.raises(ValueError, match="multiple of 90"):
        scene.forward_neighbor(start, 45)
    with pytest.raises(ValueError, match="node"):
        scene.forward_neighbor(99, 0)
    assert scene.geodesic_distance(start, scene.node_at(1.75, 0.75)) == 2.0


@pytest.mark.parametrize(
    "args, match",
    [
        (("habitat", "train", 0), "family must be one of"),
        (("replica_like", "dev", 0), "split must be one of"),
        (("replica_like", "train", 9), r"\[0, 8\]"),
        (("mp3d_like", "test", -1), r"\[0, 11\]"),
    ],
)
def test_bad_addresses_name_the_allowed_values(args, match):
    with pytest.raises(ValueError, match=match):
        load_scene(*args)


def test_floorplan_round_trips_through_arrays():
    plan = load_scene("mp3d_like", "val", 2).plan
    assert _plans_equal(floorplan_from_arrays(floorplan_to_arrays(plan)), plan)


def test_disk_cache_is_used_and_a_corrupt_file_is_rebuilt(tmp_path):
    first = load_scene("replica_like", "test", 2)
    path = embedded._scene_path("replica_like", "test", 2)
    assert path.exists()
    embedded._SCENES.clear()
    again = load_scene("replica_like", "test", 2)
    assert np.array_equal(again.positions, first.positions)
    # A partial write (truncated file) is detected, never used, and replaced.
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    embedded._SCENES.clear()
    rebuilt = load_scene("replica_like", "test", 2)
    assert np.array_equal(rebuilt.neighbors, first.neighbors)
    assert embedded.read_npz_checked(path) is not None
    # A file whose content was altered fails its checksum.
    with np.load(path) as stored:
        arrays = {k: stored[k] for k in stored.files}
    assert "checksum" in arrays
    arrays["positions"] = arrays["positions"] + 1.0
    np.savez(path, **arrays)
    assert embedded.read_npz_checked(path) is None
    embedded._SCENES.clear()
    assert np.array_equal(load_scene("replica_like", "test", 2).positions, first.positions)
    assert not list(path.parent.glob("*.tmp"))


def test_spectrogram_cache_counts_one_miss_then_hits():
    from sb3_davnav.world import scene as scene_module

    scene = load_scene("replica_like", "train", 0)
    clip = np.sin(np.arange(4410, dtype=np.float32) * 0.3)
    key = ("test-cache-counter", 4410)  # a sound key no other test uses
    hits0, misses0 = scene_module.spectrogram_cache_stats()
    first = scene.hear(key, clip, 0, 1, 90)
    second = scene.hear(key, clip, 0, 1, 90)
    hits1, misses1 = scene_module.spectrogram_cache_stats()
    assert second is first
    assert (hits1 - hits0, misses1 - misses0) == (1, 1)


def test_env_benchmark_reports_the_share_of_uncached_spectrograms():
    from sb3_davnav.benchmarks.env import CONFIGS, run

    rows = run(steps=30, repeats=1, warmup=0, configs={"raw static clean": CONFIGS["raw static clean"]})
    assert rows[0]["steps_per_s"] > 0
    assert 0.0 < rows[0]["spectrogram_misses"] <= 1.0
