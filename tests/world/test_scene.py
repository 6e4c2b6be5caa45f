"""Scenes: the navigation graph of a floor plan, headings, and the process-wide caches."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from sb3_davnav.datasets.embedded import load_scene
from sb3_davnav.world.floorplan import FloorPlan, Room
from sb3_davnav.world.scene import Scene

pytestmark = pytest.mark.usefixtures("scene_cache")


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
