"""The SoundSpaces 1.0 layout: export of a hand-built scene, reading it back, conventions
checked against independent math, and refusal of broken or malicious data."""

from __future__ import annotations

import gzip
import json
import logging
import math
import os
import pickle
from pathlib import Path

import numpy as np
import pytest

nx = pytest.importorskip("networkx")

from sb3_davnav.datasets.base import SceneSource  # noqa: E402
from sb3_davnav.datasets.episodes import Episode  # noqa: E402
from sb3_davnav.datasets.export import export_folder_name, export_soundspaces  # noqa: E402
from sb3_davnav.datasets.soundspaces import (  # noqa: E402
    DATASETS,
    SoundSpacesSource,
    heading_for_rotation,
    load_pickle_restricted,
    read_points,
    rir_azimuth_for_heading,
    rotation_for_heading,
)
from sb3_davnav.envs.audiogoal import AudioGoalEnv  # noqa: E402
from sb3_davnav.world.floorplan import Doorway, FloorPlan, Furniture, Room  # noqa: E402
from sb3_davnav.world.scene import Scene  # noqa: E402
from sb3_davnav.world.spectrogram import binaural_spectrogram  # noqa: E402

MAX_PAIRS = 3
HEADINGS = (0, 90, 180, 270)
TRAIN, VAL = "train_multiple", "val_multiple_unheard"  # the SoundSpaces names of the exported splits


def _two_rooms() -> FloorPlan:
    """Room 0 [0, 2] x [0, 1.5] and room 1 [2, 3.5] x [0, 1.5], a 0.5 m doorway at
    x = 2, y in [0.5, 1.0], and a shelf in room 0's north-west corner (blocks one node)."""
    walls = [
        (0, 0, 2, 0, 0, -1), (2, 0, 3.5, 0, 1, -1), (0, 1.5, 2, 1.5, 0, -1), (2, 1.5, 3.5, 1.5, 1, -1),
        (0, 0, 0, 1.5, 0, -1), (3.5, 0, 3.5, 1.5, 1, -1),
        (2, 0, 2, 0.5, 0, 1), (2, 1.0, 2, 1.5, 0, 1),
    ]
    w = np.array(walls, dtype=np.float64)
    return FloorPlan(
        rooms=(Room(0, 0, 2, 1.5), Room(2, 0, 3.5, 1.5)),
        walls=w[:, :4],
        wall_rooms=w[:, 4:].astype(np.int64),
        doorways=(Doorway(2, 0.5, 2, 1.0, rooms=(0, 1)),),
        furniture=(Furniture(0.0, 1.0, 0.5, 1.5, height=1.7, kind="shelf"),),
        ceiling_height=2.6,
        width=3.5,
        length=1.5,
    )


class _HandSource(SceneSource):
    """One hand-built scene in the train split and one (the same plan) in val."""

    def __init__(self) -> None:
        self.name, self.grid_size, self.sample_rate = "tiny", 0.5, 44100
        self._scenes = {
            split: Scene(_two_rooms(), grid_size=0.5, sample_rate=44100, family="tiny", split=split)
            for split in ("train", "val")
        }

    def splits(self) -> dict[str, int]:
        return {"train": 1, "val": 1}

    def scene(self, split: str, index: int) -> Scene:
        self.count(split)
        return self._scenes[split]


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> tuple[_HandSource, Path]:
    source = _HandSource()
    root = tmp_path_factory.mktemp("soundspaces")
    export_soundspaces(source, root, splits=("train", "val"), max_pairs=MAX_PAIRS, episodes_per_scene=2)
    return source, root


# ---------------------------------------------------------------------- conventions
def test_heading_mapping_follows_habitat_rotation_math() -> None:
    for h in HEADINGS:
        r = math.radians(rotation_for_heading(h))
        # Habitat: forward is -Z at rotation 0; rotation r is about +Y (right-handed).
        ry = np.array([[math.cos(r), 0, math.sin(r)], [0, 1, 0], [-math.sin(r), 0, math.cos(r)]])
        fx, _, fz = ry @ np.array([0.0, 0.0, -1.0])
        plan_angle = math.degrees(math.atan2(-fz, fx)) % 360  # plan frame is (x, -z)
        assert round(plan_angle) % 360 == h
        assert heading_for_rotation(rotation_for_heading(h)) == h
        # RIR folders: azimuth clockwise from north (mesh +Y) of the facing direction.
        bearing = math.degrees(math.atan2(fx, -fz)) % 360
        assert round(bearing) % 360 == rir_azimuth_for_heading(h)
    # Turning left (heading + 90) is SoundSpaces' TURN_LEFT (rotation + 90).
    assert all(rotation_for_heading(h + 90) == (rotation_for_heading(h) + 90) % 360 for h in HEADINGS)
    assert [rir_azimuth_for_heading(h) for h in HEADINGS] == [90, 0, 270, 180]


# ---------------------------------------------------------------------- round trip
def test_graph_round_trip(exported) -> None:
    source, root = exported
    reader = SoundSpacesSource(root, "replica")  # splits from the episode files
    assert reader.splits() == {TRAIN: 1, VAL: 1}
    scene, original = reader.scene(TRAIN, 0), source.scene("train", 0)
    assert scene.name == "replica/" + export_folder_name(original)
    assert scene.num_nodes == original.num_nodes == 20  # 12 + 9 cells, one under the shelf
    np.testing.assert_array_equal(scene.origin, [0.0, 0.0])
    np.testing.assert_array_equal(scene.positions, original.positions)
    np.testing.assert_array_equal(scene.cells, original.cells)
    np.testing.assert_array_equal(scene.neighbors, original.neighbors)
    np.testing.assert_array_equal(scene.hops, original.hops)
    np.testing.assert_array_equal(scene.soundspaces_index, np.arange(scene.num_nodes))
    assert (scene.grid_size, scene.sample_rate) == (0.5, 44100)
    # The mesh file carries the ear height h above a floor at Habitat y = 0.
    mesh = read_points(root / "metadata" / "replica" / export_folder_name(original) / "points.txt")
    np.testing.assert_allclose(mesh[:, 2], DATASETS["replica"].mesh_height)
    np.testing.assert_array_equal(scene.habitat_to_plan(scene.habitat_points), scene.positions)


def test_forward_moves_follow_soundspaces_rule(exported) -> None:
    """SoundSpaces moves a rotation-r agent to the neighbour whose direction atan2(dz, dx)
    in Habitat's X-Z plane is (270 - r) mod 360; our forward neighbour must be that node."""
    _source, root = exported
    scene = SoundSpacesSource(root, "replica").scene(TRAIN, 0)
    with open(root / "metadata" / "replica" / scene.scene_name / "graph.pkl", "rb") as f:
        graph = pickle.load(f)  # our own file: a plain load is fine here
    for node in graph.nodes:
        p1 = graph.nodes[node]["point"]
        for h in HEADINGS:
            orientation = (270 - rotation_for_heading(h)) % 360
            expected = None
            for nb in graph[node]:
                p2 = graph.nodes[nb]["point"]
                if round(math.degrees(math.atan2(p2[2] - p1[2], p2[0] - p1[0]))) % 360 == orientation:
                    expected = nb
            assert scene.forward_neighbor(node, h) == expected


def test_depth_round_trip_per_heading(exported) -> None:
    source, root = exported
    scene, original = SoundSpacesSource(root, "replica").scene(TRAIN, 0), source.scene("train", 0)
    views = np.zeros((scene.num_nodes, 4, 128, 128, 1), np.float32)
    for node in range(scene.num_nodes):
        for k, h in enumerate(HEADINGS):
            d = scene.depth(node, h)
            assert d.shape == (128, 128, 1) and d.dtype == np.float32
            np.testing.assert_allclose(d, original.depth(node, h), atol=1e-3)
            views[node, k] = d
    # Every two headings look different somewhere, so a wrong heading map cannot pass.
    for a in range(4):
        for b in range(a + 1, 4):
            assert np.abs(views[:, a] - views[:, b]).max() > 0.05
    # The pickle holds metres keyed by SoundSpaces rotation.
    frames = load_pickle_restricted(scene.observation_file)
    np.testing.assert_allclose(frames[(3, 0)]["depth"], original.depth(3, 90)[:, :, 0] * 10, atol=1e-2)


def test_rir_round_trip_and_missing_pairs(exported, caplog: pytest.LogCaptureFixture) -> None:
    source, root = exported
    scene = SoundSpacesSource(root, "replica").scene(TRAIN, 0)
    original = source.scene("train", 0)
    n = scene.num_nodes
    pairs = [(r, s) for r in range(n) for s in range(n)][:MAX_PAIRS]
    for receiver, src in pairs:
        for h in HEADINGS:
            rir = scene.binaural_rir(src, receiver, h)
            assert rir.dtype == np.float32 and rir.shape[0] == 2
            np.testing.assert_array_equal(rir, original.binaural_rir(src, receiver, h))
    receiver, src = pairs[-1]
    assert scene.rir_file(src, receiver, 0).parent.name == "90"
    # Heard audio equals the embedded scene's (same RIR, full convolution, first n samples).
    clip = np.random.default_rng(0).standard_normal(4410).astype(np.float32)
    np.testing.assert_allclose(
        scene.hear_audio("noise", clip, src, receiver, 180),
        original.hear_audio("noise", clip, src, receiver, 180),
        rtol=1e-4, atol=1e-5,
    )
    # A pair that was not exported is silence, logged once.
    with caplog.at_level(logging.WARNING, logger="sb3_davnav.datasets.soundspaces"):
        for h in HEADINGS:
            silent = scene.binaural_rir(n - 1, n - 2, h)
            np.testing.assert_array_equal(silent, np.zeros((2, 44100), np.float32))
    assert scene.missing_rirs == 4
    assert sum("missing or unreadable" in r.getMessage() for r in caplog.records) == 1
    # An unreadable (truncated) file is silence too.
    bad = scene.rir_file(0, n - 1, 90)
    bad.write_bytes(b"RIFF\x00\x00")
    try:
        np.testing.assert_array_equal(scene.binaural_rir(0, n - 1, 90), np.zeros((2, 44100), np.float32))
    finally:
        bad.unlink()


def test_env_runs_on_exported_data(exported) -> None:
    source, root = exported
    reader = SoundSpacesSource(root, "replica")
    original = source.scene("train", 0)
    env = AudioGoalEnv(scenes=reader, split=TRAIN)
    obs, info = env.reset(seed=3)
    assert obs["spectrogram"].shape == (65, 69, 2) and obs["spectrogram"].dtype == np.float32
    seen = original.depth(info["agent_node"], info["agent_heading"])
    np.testing.assert_allclose(obs["depth"], seen, atol=1e-3)
    for action in (1, 2, 1, 3, 1):
        obs, reward, _terminated, _truncated, info = env.step(action)
        assert obs["spectrogram"].shape == (65, 69, 2)
        assert np.isfinite(reward)
    # On an exported pair the observation is the embedded scene's own spectrogram.
    n = original.num_nodes
    ep = Episode(episode_id=0, scene_index=0, start_node=0, start_heading=90, source_node=MAX_PAIRS - 1,
                 sound=env.sound_names[0], dynamic=False, seed=0, split=TRAIN)
    obs, _ = env.reset(options={"episode": ep})
    clip = env.bank.get(ep.sound, 44100)
    expected = binaural_spectrogram(original.hear_audio(ep.sound, clip, ep.source_node, 0, 90))
    np.testing.assert_allclose(obs["spectrogram"], expected, rtol=1e-4, atol=1e-4)
    assert obs["spectrogram"].max() > 0 and n > MAX_PAIRS


def test_exported_episodes_read_back(exported) -> None:
    _source, root = exported
    reader = SoundSpacesSource(root, "replica")
    episodes = reader.episodes(VAL)
    assert len(episodes) == 2 and all(ep.split == VAL and ep.scene_index == 0 for ep in episodes)
    scene = reader.scene(VAL, 0)
    assert all(scene.hops[ep.start_node, ep.source_node] > 0 for ep in episodes)
    assert reader.locate("replica/tiny_val_000") == (VAL, 0)
    assert reader.locate("replica/tiny_val_000/habitat/mesh_semantic.ply") == (VAL, 0)
    clone = pickle.loads(pickle.dumps(reader))  # subprocess envs pickle the source
    np.testing.assert_array_equal(clone.scene(VAL, 0).neighbors, scene.neighbors)


# ---------------------------------------------------------------------- real-looking data
def _write_scene(root: Path, name: str, points_h: np.ndarray, edges: list[tuple[int, int]]) -> Path:
    folder = root / "metadata" / "replica" / name
    folder.mkdir(parents=True)
    h = DATASETS["replica"].mesh_height
    with open(folder / "points.txt", "w") as f:
        for k, (x, y, z) in enumerate(points_h):
            f.write(f"{k}\t{x}\t{-z}\t{y + h}\n")
    graph = nx.Graph()
    for k, p in enumerate(points_h):
        graph.add_node(k, point=tuple(np.float64(v) for v in p))  # numpy scalars, as SoundSpaces
    graph.add_edges_from(edges)
    with open(folder / "graph.pkl", "wb") as f:
        pickle.dump(graph, f, protocol=2)
    return folder


def test_offset_grid_islands_and_plain_soundspaces_episodes(tmp_path: Path) -> None:
    """Habitat points off the half-grid lattice and at negative coordinates, a stray island,
    and an episode file in SoundSpaces' own format (content/ folder, no sb3_davnav record)."""
    g = 0.5
    # A 3 x 2 block at x = -2.3 + 0.5 i, z = 1.1 - 0.5 j (plan y = -z), floor y = 0.2,
    # then two island nodes far away.
    block = [(-2.3 + g * i, 0.2, 1.1 - g * j) for j in range(2) for i in range(3)]
    island = [(5.2, 0.2, 1.1), (5.7, 0.2, 1.1)]
    pts = np.array(block + island)
    edges = [(0, 1), (1, 2), (3, 4), (4, 5), (0, 3), (1, 4), (2, 5), (6, 7)]
    _write_scene(tmp_path, "flat_0", pts, edges)
    content = tmp_path / "datasets" / "replica" / "v1" / "val" / "content"
    content.mkdir(parents=True)
    with gzip.open(content.parent / "val.json.gz", "wt") as f:
        json.dump({"episodes": []}, f)
    theta = math.radians(90.0)  # rotation 90 about +Y: facing west
    episode = {
        "episode_id": "7", "scene_id": "replica/flat_0/habitat/mesh_semantic.ply",
        "start_position": [-2.3, 0.2, 1.1],
        "start_rotation": [0, math.sin(theta / 2), 0, math.cos(theta / 2)],
        "goals": [{"position": [-1.3, 0.2, 0.6], "radius": 1e-5}],
        "info": {"geodesic_distance": 1.5, "num_action": 4, "sound": "telephone.wav"},
    }
    with gzip.open(content / "flat_0.json.gz", "wt") as f:
        json.dump({"episodes": [episode]}, f)

    reader = SoundSpacesSource(tmp_path, "replica")
    assert reader.splits() == {"val": 1}
    scene = reader.scene("val", 0)
    assert scene.num_nodes == 6  # the island is dropped
    np.testing.assert_array_equal(scene.soundspaces_index, np.arange(6))
    assert scene.cells.min() == 0
    np.testing.assert_allclose(scene.positions, (scene.cells + 0.5) * g)
    np.testing.assert_allclose(scene.habitat_to_plan(scene.habitat_points), scene.positions, atol=1e-9)
    # Plan y = -z: row j = 1 (z = 0.6) lies north of row j = 0 (z = 1.1).
    assert scene.forward_neighbor(0, 90) == 3 and scene.forward_neighbor(0, 0) == 1
    assert scene.forward_neighbor(0, 180) is None
    (ep,) = reader.episodes("val")
    assert (ep.start_node, ep.source_node, ep.start_heading, ep.sound) == (0, 5, 180, "telephone")
    assert ep.episode_id == 7 and scene.geodesic_distance(0, 5) == 1.5
    # The file's num_action is n*; 4 is no shortest path's count (facing west, 6 or 7): reported.
    assert ep.optimal_actions == 4
    check = reader.episode_checks["val"]
    assert (check.episodes, check.num_action_off_paths, check.geodesic_mismatches) == (1, 1, 0)
    # Missing rendered observations and RIR folders are named.
    with pytest.raises(ValueError, match=r"scene_observations/replica/flat_0\.pkl"):
        scene.depth(0, 90)
    with pytest.raises(ValueError, match=r"binaural_rirs/replica/flat_0/0"):
        scene.binaural_rir(1, 0, 90)


# ---------------------------------------------------------------------- refusals
class _Exploit:
    def __init__(self, target: Path) -> None:
        self.target = target

    def __reduce__(self):
        return (os.makedirs, (str(self.target),))


def test_malicious_graph_pickle_is_refused(tmp_path: Path) -> None:
    folder = _write_scene(tmp_path, "evil_0", np.array([(0.25, 0.0, -0.25), (0.75, 0.0, -0.25)]), [(0, 1)])
    marker = tmp_path / "pwned"
    with open(folder / "graph.pkl", "wb") as f:
        pickle.dump({"graph": _Exploit(marker)}, f)
    reader = SoundSpacesSource(tmp_path, "replica", splits={"train": ["evil_0"]})
    with pytest.raises(ValueError, match=r"evil_0/graph\.pkl.*'os\.makedirs'"):
        reader.scene("train", 0)
    assert not marker.exists()
    with open(folder / "graph.pkl", "wb") as f:
        pickle.dump(os.system, f)
    with pytest.raises(ValueError, match=r"graph\.pkl.*system"):
        reader.scene("train", 0)
    # Builtins that are not plain data types are refused too.
    with open(folder / "graph.pkl", "wb") as f:
        pickle.dump(eval, f)
    with pytest.raises(ValueError, match=r"graph\.pkl.*builtins\.eval"):
        reader.scene("train", 0)


@pytest.mark.parametrize(
    ("payload", "match"),
    [
        # 30 bytes that would make a list of a million ints (the 49 bytes made 765 MB).
        (b"cbuiltins\nlist\n(cbuiltins\nrange\n(J\x40\x42\x0f\x00tRtR.", r"list\(\) of a range"),
        (b"cbuiltins\nbytes\n(L1000000000000000000000000000000L\ntR.", r"bytes\(\) of a size"),  # OverflowError
        (b"c_codecs\nencode\n(Vx\nVno-such-codec\ntR.", r"_codecs\.encode of a str to 'no-such-codec'"),
        (b"cnumpy\nndarray\n((J\x40\x42\x0f\x00ttR.", r"calling ndarray\(\)"),
        (b"cnumpy.core.multiarray\n_reconstruct\n(cnumpy\nndarray\n(J\x40\x42\x0f\x00tVb\ntR.", "shape"),
        (b"cbuiltins\nset\n(cbuiltins\nrange\n(J\x40\x42\x0f\x00tRtR.", r"set\(\) of a range"),
        (b"ccopyreg\n_reconstructor\n(cbuiltins\nlist\ncbuiltins\nlist\ncbuiltins\nrange\n(J\x40\x42\x0f\x00tRtR.",
         r"list\(\) of a range"),
        (b"\x80\x02]q\x00(K\x01K\x02", "not a readable pickle"),  # truncated
    ],
)
def test_pickles_that_would_make_more_than_they_hold_are_refused_naming_the_file(tmp_path, payload, match) -> None:
    path = tmp_path / "graph.pkl"
    path.write_bytes(payload)
    with pytest.raises(ValueError, match=r"graph\.pkl.*" + match):
        load_pickle_restricted(path)


def test_plain_data_still_unpickles_and_big_files_are_refused_unread(tmp_path, monkeypatch) -> None:
    from sb3_davnav.safety import unpickler as safe_pickle

    data = {"nodes": list(range(5)), "names": {"a", "b"}, "frozen": frozenset([1]), "blob": b"\x00\xff" * 3,
            "array": np.arange(6, dtype=np.float32).reshape(2, 3), "scalar": np.float64(2.5), "t": (1, 2.0)}
    path = tmp_path / "data.pkl"
    for protocol in range(0, pickle.HIGHEST_PROTOCOL + 1):
        path.write_bytes(pickle.dumps(data, protocol=protocol))
        loaded = load_pickle_restricted(path)
        assert np.array_equal(loaded.pop("array"), data["array"])
        assert loaded == {k: v for k, v in data.items() if k != "array"}, protocol
    monkeypatch.setattr(safe_pickle, "MAX_PICKLE_BYTES", 100)
    with pytest.raises(ValueError, match=r"data\.pkl: refusing to unpickle .* bytes \(at most 100\)"):
        load_pickle_restricted(path)


def test_broken_files_are_named(tmp_path: Path) -> None:
    folder = _write_scene(tmp_path, "flat_1", np.array([(0.25, 0.0, -0.25), (0.75, 0.0, -0.25)]), [(0, 1)])
    reader = SoundSpacesSource(tmp_path, "replica", splits={"train": ["flat_1"]})
    assert reader.scene("train", 0).num_nodes == 2

    good = (folder / "points.txt").read_text()
    (folder / "points.txt").write_text(good + "2\t0.5\tnot-a-number\t1.5\n")
    with pytest.raises(ValueError, match=r"flat_1/points\.txt line 3"):
        SoundSpacesSource(tmp_path, "replica", splits={"train": ["flat_1"]}).scene("train", 0)
    (folder / "points.txt").write_text("0\t0.25\t0.25\n")
    with pytest.raises(ValueError, match=r"flat_1/points\.txt line 1"):
        SoundSpacesSource(tmp_path, "replica", splits={"train": ["flat_1"]}).scene("train", 0)
    (folder / "points.txt").write_text(good)

    # A diagonal edge is not a 4-connected grid move.
    _write_scene(tmp_path, "flat_2", np.array([(0.25, 0.0, -0.25), (0.75, 0.0, -0.75)]), [(0, 1)])
    with pytest.raises(ValueError, match=r"flat_2/graph\.pkl: edge \(0, 1\)"):
        SoundSpacesSource(tmp_path, "replica", splits={"train": ["flat_2"]}).scene("train", 0)
    (tmp_path / "metadata" / "replica" / "flat_2" / "graph.pkl").write_bytes(b"\x80\x04garbage")
    with pytest.raises(ValueError, match=r"flat_2/graph\.pkl is not a readable pickle"):
        SoundSpacesSource(tmp_path, "replica", splits={"train": ["flat_2"]}).scene("train", 0)

    with pytest.raises(ValueError, match=r"no metadata folder .*metadata/replica/nowhere"):
        SoundSpacesSource(tmp_path, "replica", splits={"train": ["nowhere"]})
    with pytest.raises(ValueError, match=r"pass splits="):
        SoundSpacesSource(tmp_path, "replica")
    with pytest.raises(ValueError, match=r"dataset must be one of \['mp3d', 'replica'\]"):
        SoundSpacesSource(tmp_path, "gibson")
    with pytest.raises(ValueError, match=r"metadata/mp3d does not exist"):
        SoundSpacesSource(tmp_path, "mp3d", splits={"train": ["flat_1"]})


def test_export_validates_its_arguments(tmp_path: Path) -> None:
    source = _HandSource()
    with pytest.raises(ValueError, match=r"dataset_name 'mp3d' means a 1.0 m grid at 16000 Hz"):
        export_soundspaces(source, tmp_path, splits=("train",), dataset_name="mp3d")
    with pytest.raises(ValueError, match=r"split must be one of \['train', 'val'\]"):
        export_soundspaces(source, tmp_path, splits=("test",))
    with pytest.raises(ValueError, match=r"scenes: index 3 of split 'train'"):
        export_soundspaces(source, tmp_path, splits=("train",), scenes=[3])
    with pytest.raises(ValueError, match=r"max_pairs must be None or an integer >= 0"):
        export_soundspaces(source, tmp_path, splits=("train",), max_pairs=-1)
    assert not (tmp_path / "metadata").exists()
