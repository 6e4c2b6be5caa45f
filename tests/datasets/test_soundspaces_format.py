"""Real SoundSpaces data in and out: the export read by a loader written here from SoundSpaces'
documented format (not the package's reader), pickles numpy 1.x and networkx 2.x load, a
reader as strict as SoundSpaces, ``num_action`` as SNA's n*, SoundSpaces' split names, its
sound split shipped as data, and a round trip of an embedded scene family."""

from __future__ import annotations

import dataclasses
import gzip
import itertools
import json
import logging
import math
import pickle
import pickletools
from pathlib import Path
from typing import Any

import numpy as np
import pytest

nx = pytest.importorskip("networkx")

from sb3_davnav.common.errors import DataError, InputError  # noqa: E402
from sb3_davnav.datasets.base import SceneSource  # noqa: E402
from sb3_davnav.datasets.embedded import EmbeddedSceneSource  # noqa: E402
from sb3_davnav.datasets.episodes import (  # noqa: E402
    Episode,
    fixed_set_size,
    sample_episode,
    shortest_path_action_count,
    split_role,
)
from sb3_davnav.datasets.export import SOUNDSPACES_SPLIT_NAMES, export_soundspaces  # noqa: E402
from sb3_davnav.datasets.soundspaces import SoundSpacesSource  # noqa: E402
from sb3_davnav.datasets.soundspaces_layout import DATASETS  # noqa: E402
from sb3_davnav.envs.audiogoal import AudioGoalEnv  # noqa: E402
from sb3_davnav.envs.metrics import count_optimal_actions  # noqa: E402
from sb3_davnav.world.floorplan import FloorPlan, Room  # noqa: E402
from sb3_davnav.world.scene import Scene  # noqa: E402
from sb3_davnav.world.sounds import NAMED_SPLIT_FILES, SoundBank, split_file_path  # noqa: E402

VAL = SOUNDSPACES_SPLIT_NAMES["val"]
TRAIN = SOUNDSPACES_SPLIT_NAMES["train"]


# ---------------------------------------------------------------------- a small source
def _open_plan() -> FloorPlan:
    """One open 2.5 m x 2 m room: 5 x 4 nodes on the 0.5 m grid."""
    return FloorPlan(
        rooms=(Room(0, 0, 2.5, 2.0),),
        walls=np.array([(0, 0, 2.5, 0), (0, 2, 2.5, 2), (0, 0, 0, 2), (2.5, 0, 2.5, 2)], dtype=np.float64),
        wall_rooms=np.array([(0, -1)] * 4, dtype=np.int64),
        doorways=(),
        furniture=(),
        ceiling_height=2.6,
        width=2.5,
        length=2.0,
    )


class _Small(SceneSource):
    def __init__(self) -> None:
        self.name, self.grid_size, self.sample_rate = "small", 0.5, 44100
        self._scenes = {s: Scene(_open_plan(), grid_size=0.5, sample_rate=44100, family="small", split=s)
                        for s in ("train", "val")}

    def splits(self) -> dict[str, int]:
        return {"train": 1, "val": 1}

    def scene(self, split: str, index: int) -> Scene:
        self.count(split)
        return self._scenes[split]


@pytest.fixture(scope="module")
def small_export(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("soundspaces_format")
    export_soundspaces(_Small(), root, splits=("train", "val"), max_pairs=2, episodes_per_scene=6, seed=3)
    return root


# ---------------------------------------------------------------------- an independent loader
@dataclasses.dataclass(kw_only=True)
class NavigationGoal:
    """habitat's goal: keyword-only fields, an unknown key fails."""

    position: list
    radius: float | None = None


@dataclasses.dataclass(kw_only=True)
class NavigationEpisode:
    """habitat's NavigationEpisode as SoundSpaces builds it, ``NavigationEpisode(**episode)``."""

    episode_id: str
    scene_id: str
    start_position: list
    start_rotation: list
    info: dict | None = None
    goals: list = dataclasses.field(default_factory=list)
    start_room: str | None = None
    shortest_paths: list | None = None


def soundspaces_load(root: Path, dataset: str, split: str) -> list[NavigationEpisode]:
    """Load a split as SoundSpaces 1.0 does: data/datasets/audionav/<dataset>/v1/<split>/<split>.json.gz,
    then content/<scene>.json.gz when that folder exists; episodes built with keyword-only fields."""
    split_dir = root / "datasets" / "audionav" / dataset / "v1" / split
    with gzip.open(split_dir / f"{split}.json.gz", "rt") as f:
        data = json.load(f)
    items = list(data["episodes"])
    if (split_dir / "content").is_dir():
        for path in sorted((split_dir / "content").glob("*.json.gz")):
            with gzip.open(path, "rt") as f:
                items += json.load(f)["episodes"]
    episodes = []
    for item in items:
        episode = NavigationEpisode(**item)  # TypeError on any key outside the class
        episode.goals = [NavigationGoal(**goal) for goal in episode.goals]
        episodes.append(episode)
    return episodes


def _forward_xz(rotation_deg: float) -> np.ndarray:
    """A Habitat agent's facing direction (x, z) at rotation r about +Y: R_y(r) (0, 0, -1)."""
    r = math.radians(rotation_deg)
    return np.array([-math.sin(r), -math.cos(r)])


def _count_along(path: list[int], points: dict, rotation_deg: float) -> int:
    """Turns (90 degrees each, 2 for a reversal) + forwards + STOP along a node path."""
    facing = _forward_xz(rotation_deg)
    count = 1
    for a, b in itertools.pairwise(path):
        step = np.array([points[b][0] - points[a][0], points[b][2] - points[a][2]])
        step /= np.linalg.norm(step)
        cos = float(np.clip(facing @ step, -1, 1))
        count += round(math.degrees(math.acos(cos)) / 90) + 1
        facing = step
    return count


def _node_of(points: dict, position: list) -> int:
    hits = [n for n, p in points.items() if np.allclose(p, position)]  # SoundSpaces' exact match
    assert len(hits) == 1, f"position misalignment {position}"
    return hits[0]


def test_export_loads_in_soundspaces_format(small_export: Path) -> None:
    root = small_export
    bank = SoundBank.default()
    for split, sound_split in ((TRAIN, "heard"), (VAL, "val")):
        assert split in ("train_multiple", "val_multiple_unheard")
        episodes = soundspaces_load(root, "replica", split)
        assert len(episodes) == 6
        for ep in episodes:
            assert isinstance(ep.episode_id, str) and ep.start_room is None and ep.shortest_paths is None
            scene = ep.scene_id.split("/")[0]
            assert ep.scene_id == f"{scene}/habitat/mesh_semantic.ply"  # Replica's form
            meta = root / "metadata" / "replica" / scene
            assert (meta / "points.txt").is_file()
            assert (root / "scene_observations" / "replica" / f"{scene}.pkl").is_file()
            assert ep.info is not None and set(ep.info) == {"geodesic_distance", "num_action", "sound", "sb3_davnav"}
            wav = ep.info["sound"] + ".wav"  # SoundSpaces appends the extension
            assert not ep.info["sound"].endswith(".wav") and wav[:-4] in bank.names(sound_split)
            assert isinstance(ep.info["num_action"], int) and not isinstance(ep.info["num_action"], bool)
            with open(meta / "graph.pkl", "rb") as f:
                graph = pickle.load(f)  # our own export: a plain load is fine here
            points = {n: graph.nodes[n]["point"] for n in graph.nodes}
            start, goal = _node_of(points, ep.start_position), _node_of(points, ep.goals[0].position)
            assert ep.goals[0].radius == pytest.approx(1e-5)
            qx, qy, qz, qw = ep.start_rotation
            assert qx == 0 and qz == 0 and qy * qy + qw * qw == pytest.approx(1)
            rotation = math.degrees(2 * math.atan2(qy, qw))
            assert rotation / 90 == pytest.approx(round(rotation / 90))
            hops = nx.shortest_path_length(graph, start, goal)
            assert ep.info["geodesic_distance"] == pytest.approx(hops * 0.5)
            counts = {_count_along(p, points, rotation) for p in nx.all_shortest_paths(graph, start, goal)}
            assert ep.info["num_action"] in counts  # along one shortest path, as SoundSpaces counts


# ---------------------------------------------------------------------- pickles for numpy 1.x
def _globals(path: Path) -> tuple[int, set[str]]:
    protocol, modules = 0, set()
    for op, arg, _ in pickletools.genops(path.read_bytes()):
        if op.name == "PROTO":
            assert isinstance(arg, int)
            protocol = arg
        assert op.name not in ("STACK_GLOBAL", "INST", "OBJ"), f"{path.name}: {op.name}"
        if op.name == "GLOBAL":
            modules.add(str(arg).split(" ")[0])
    return protocol, modules


def test_exported_pickles_refer_to_no_numpy_core_module(small_export: Path) -> None:
    graph_files = sorted(small_export.glob("metadata/replica/*/graph.pkl"))
    observation_files = sorted(small_export.glob("scene_observations/replica/*.pkl"))
    assert graph_files and observation_files
    for path in graph_files:
        protocol, modules = _globals(path)
        assert protocol <= 3 and modules == {"networkx.classes.graph"}  # no numpy at all
        with open(path, "rb") as f:
            graph = pickle.load(f)
        assert set(vars(graph)) == {"graph", "_node", "_adj"}  # what networkx 2.x builds a Graph from
        assert all(type(v) is float for _, p in graph.nodes(data="point") for v in p)
    for path in observation_files:
        protocol, modules = _globals(path)
        assert protocol <= 3
        assert modules <= {"numpy", "numpy.core.multiarray"} and not any(m.startswith("numpy._core") for m in modules)
        with open(path, "rb") as f:
            frames = pickle.load(f)
        frame = frames[(0, 0)]["depth"]
        assert frame.dtype == np.float32 and frame.shape == (128, 128)


# ---------------------------------------------------------------------- a strict reader
def _write_two_floor_scene(root: Path) -> None:
    """A 3 x 2 block on the ground floor (y = 0) and a 2-node island 3 m above it."""
    folder = root / "metadata" / "replica" / "house_0"
    folder.mkdir(parents=True)
    ground = [(0.25 + 0.5 * i, 0.0, -0.25 - 0.5 * j) for j in range(2) for i in range(3)]
    upper = [(0.25, 3.0, -0.25), (0.75, 3.0, -0.25)]
    points = ground + upper
    h = DATASETS["replica"].mesh_height
    rows = [f"{k}\t{x}\t{-z}\t{y + h}\n" for k, (x, y, z) in enumerate(points)]
    folder.joinpath("points.txt").write_text("".join(rows))
    graph = nx.Graph()
    for k, p in enumerate(points):
        graph.add_node(k, point=p)
    graph.add_edges_from([(0, 1), (1, 2), (3, 4), (4, 5), (0, 3), (1, 4), (2, 5), (6, 7)])
    with open(folder / "graph.pkl", "wb") as f:
        pickle.dump(graph, f, protocol=3)


def _item(episode_id: str, start: list, goal: list, rotation: float = 0.0, **info: Any) -> dict:
    theta = math.radians(rotation)
    return {
        "episode_id": episode_id, "scene_id": "house_0/habitat/mesh_semantic.ply",
        "start_position": start, "start_rotation": [0.0, math.sin(theta / 2), 0.0, math.cos(theta / 2)],
        "info": {"geodesic_distance": 1.5, "num_action": 6, "sound": "telephone", **info},
        "goals": [{"position": goal, "radius": 1e-5}], "start_room": None, "shortest_paths": None,
    }


def _write_split(root: Path, split: str, items: list[dict]) -> Path:
    path = root / "datasets" / "audionav" / "replica" / "v1" / split / f"{split}.json.gz"
    path.parent.mkdir(parents=True, exist_ok=True)
    with gzip.open(path, "wt") as f:
        json.dump({"episodes": items}, f)
    return path


# Start node 0 at (0.25, 0, -0.25) facing north (rotation 0); goal node 5 at (1.25, 0, -0.75).
START, GOAL = [0.25, 0.0, -0.25], [1.25, 0.0, -0.75]


@pytest.mark.parametrize(
    ("goal", "match"),
    [
        ([0.75 + 0.3, 0.0, -0.75], r"goal position .* is 0\.200 m from the nearest node of replica/house_0 "
                                   r"\(allowed 0\.050 m\)"),
        ([0.75, 3.0, -0.25], r"goal position .* stands on node 7 of graph\.pkl, which is outside the largest"),
        ([1.25, 3.0, -0.75], r"goal position .* is 3\.000 m from the nearest node"),
    ],
    ids=["off-grid", "dropped-floor", "above-the-floor"],
)
def test_misaligned_positions_are_refused_in_one_line(tmp_path: Path, goal: list, match: str) -> None:
    _write_two_floor_scene(tmp_path)
    path = _write_split(tmp_path, "val_telephone", [_item("3", START, GOAL), _item("11", START, goal)])
    reader = SoundSpacesSource(tmp_path, "replica")
    with pytest.raises(DataError, match=match) as caught:
        reader.episodes("val_telephone")
    message = str(caught.value)
    assert "\n" not in message and message.startswith(f"{path}: episode '11': ")
    assert "Position misalignment" in message


def test_rotations_off_the_four_headings_are_refused(tmp_path: Path) -> None:
    _write_two_floor_scene(tmp_path)
    _write_split(tmp_path, "val_telephone", [_item("4", START, GOAL, rotation=45.0)])
    with pytest.raises(DataError, match=r"episode '4': start_rotation .* multiple of 90"):
        SoundSpacesSource(tmp_path, "replica").episodes("val_telephone")


def test_num_action_is_optimal_actions_and_mismatches_are_reported_once(tmp_path: Path, caplog) -> None:
    _write_two_floor_scene(tmp_path)
    # Facing north from node 0 to node 5 (2 east, 1 north of it): the shortest paths take
    # 5 (north, turn, east, east), 6 (east, east, north) or 7 (east, north, east) actions.
    items = [
        _item("1", START, GOAL, num_action=6),  # a turn-heavier shortest path: accepted as n*
        _item("2", START, GOAL, num_action=9),  # no shortest path has 9 actions: a mismatch
        _item("3", START, GOAL, geodesic_distance=2.5),  # the graph says 1.5 m
        _item("4", START, GOAL, num_action=None),  # no n*: the least count stands
    ]
    _write_split(tmp_path, "test_telephone", items)
    reader = SoundSpacesSource(tmp_path, "replica")
    with caplog.at_level(logging.INFO, logger="sb3_davnav.datasets.soundspaces"):
        episodes = reader.episodes("test_telephone")
        reader.episodes("test_telephone")  # read once: no second report
    assert [ep.optimal_actions for ep in episodes] == [6, 9, 6, None]
    scene = reader.scene("test_telephone", 0)
    assert count_optimal_actions(scene.neighbors, 0, 90, 5) == 5
    check = reader.episode_checks["test_telephone"]
    assert (check.num_action_off_paths, check.geodesic_mismatches, check.num_action_above_least,
            check.no_num_action) == (1, 1, 2, 1)
    lines = [r for r in caplog.records if r.name == "sb3_davnav.datasets.soundspaces"]
    assert len(lines) == 1 and lines[0].levelno == logging.WARNING
    text = lines[0].getMessage()
    assert "\n" not in text
    assert "num_action matches no shortest path of the graph in 1 (first: episode '2': num_action 9, shortest " \
           "paths 5..7)" in text
    assert "geodesic_distance differs from the graph's in 1 (by up to 1.000 m" in text


def test_an_episode_s_optimal_actions_is_sna_s_denominator() -> None:
    """A hand-made episode's optimal_actions is the n* of SNA (and DSNA, the source static)."""
    env = AudioGoalEnv("replica_like", split="val", sounds="val")
    scene = env.scene_source.scene("val", 0)
    start, goal = 0, int(np.flatnonzero(scene.hops[0] == 6)[0])
    least = count_optimal_actions(scene.neighbors, start, 90, goal)

    def detour(optimal_actions: int | None) -> dict:
        ep = Episode(episode_id=1, scene_index=0, start_node=start, start_heading=90, source_node=goal,
                     sound=env.sound_names[0], dynamic=False, seed=0, split="val", optimal_actions=optimal_actions)
        env.reset(options={"episode": ep})
        info: dict = {}
        for action in (2, 3):  # a left turn and back: two actions no shortest path needs
            info = env.step(action)[4]
        while True:
            _obs, _, terminated, _, info = env.step(env.oracle_action())
            if terminated:
                return info

    default, own = detour(None), detour(least + 1)
    n = default["num_actions"]
    assert default["is_success"] and n >= least + 2  # the detour's two turns, then the oracle
    assert default["sna"] == pytest.approx(least / n)
    assert own["sna"] == pytest.approx((least + 1) / n) and own["dsna"] == own["sna"]
    assert own["spl"] == default["spl"] and own["dspl"] == default["dspl"]


# ---------------------------------------------------------------------- split names
def test_split_roles_and_defaults_follow_the_name() -> None:
    for name, role in (("train", "train"), ("train_telephone", "train"), ("train_multiple", "train"),
                       ("val_multiple_unheard", "val"), ("test_telephone", "test"),
                       ("test_multiple_unheard", "test"), ("holdout", None), ("trainer", None)):
        assert split_role(name) == role, name
    assert (fixed_set_size("val_telephone"), fixed_set_size("test_multiple_unheard")) == (500, 1000)
    assert fixed_set_size("holdout") is None


def test_fixed_episodes_on_soundspaces_split_names(small_export: Path) -> None:
    reader = SoundSpacesSource(small_export, "replica")
    env = AudioGoalEnv(scenes=reader, split=VAL, sounds="val", episodes="fixed")
    shipped = reader.episodes(VAL)
    assert env.fixed_episode_set() == shipped and len(shipped) == 6
    env.reset(seed=0)
    assert env.episode == shipped[0]
    # dynamic_fraction: one rule whatever the split is called.
    assert AudioGoalEnv(scenes=reader, split=TRAIN, dynamic=True).dynamic_fraction == 0.5
    assert AudioGoalEnv(scenes=reader, split=VAL, sounds="val", dynamic=True).dynamic_fraction == 1.0
    # The dynamic task has no shipped set: it draws its own, sized by the split's role.
    dynamic = AudioGoalEnv(scenes=reader, split=VAL, sounds="val", dynamic=True)
    assert len(dynamic.fixed_episode_set()) == 500 and dynamic.fixed_episode_set(3)[0].dynamic
    # Where evaluation names a split: the fixed sets and the conditions take SoundSpaces' names too.
    from sb3_davnav.envs.kinds import Condition, EnvConfig
    from sb3_davnav.evaluation.evaluate import fixed_episodes

    config = EnvConfig("AudioGoal-v0", {"scenes": reader, "split": VAL, "sounds": "val"})
    assert fixed_episodes(config, 2) == shipped[:2]
    assert Condition("unheard", scene_split=VAL).sound_split == "val"
    assert Condition("unheard", scene_split="test_multiple_unheard").sound_split == "unheard"
    with pytest.raises(InputError, match="only val and test splits"):
        fixed_episodes(EnvConfig("AudioGoal-v0", {"scenes": reader, "split": TRAIN}))
    with pytest.raises(InputError, match="scene_split must be one of"):
        Condition(scene_split=TRAIN)


def test_shipped_episodes_need_their_sounds(tmp_path: Path) -> None:
    _write_two_floor_scene(tmp_path)
    _write_split(tmp_path, "test_telephone", [_item("1", START, GOAL)])
    reader = SoundSpacesSource(tmp_path, "replica")
    with pytest.raises(InputError, match=r"plays sound 'telephone', which the sound bank .* lacks: pass sounds="):
        AudioGoalEnv(scenes=reader, split="test_telephone", sounds="unheard", episodes="fixed")


# ---------------------------------------------------------------------- the shipped sound split
def _wav_folder(folder: Path, names: list[str]) -> Path:
    from scipy.io import wavfile

    folder.mkdir(parents=True)
    rng = np.random.default_rng(0)
    for name in names:
        wavfile.write(folder / f"{name}.wav", 16000, (0.1 * rng.standard_normal(1600)).astype(np.float32))
    return folder


def test_soundspaces_sound_split_ships_with_the_package(tmp_path: Path) -> None:
    path = split_file_path("soundspaces")
    assert path.is_file() and path.parent.name == "data" and path.name == NAMED_SPLIT_FILES["soundspaces"]
    spec = json.loads(path.read_text())
    assert len(spec["val"]) == 11 and len(spec["unheard"]) == 18 and spec["heard"] == "*"
    # By file, not class: fan_4 / fan_6 are val sounds, fan / fan_7 unheard ones.
    assert {"fan_4", "fan_6"} <= set(spec["val"]) and {"fan", "fan_7"} <= set(spec["unheard"])
    heard = ["bell_1", "dog", "fan_2", "person_1"]
    folder = _wav_folder(tmp_path / "1s_all", spec["val"] + spec["unheard"] + heard)
    bank = SoundBank.from_folder(folder, split_file="soundspaces")
    assert bank.names("val") == sorted(spec["val"]) and bank.names("unheard") == sorted(spec["unheard"])
    assert bank.names("heard") == heard  # the rest of the folder
    env = AudioGoalEnv("replica_like", split="test", sounds=str(folder), sound_split="unheard",
                       sound_split_file="soundspaces")
    assert env.sound_names == sorted(spec["unheard"])
    # A folder that lacks a listed file is refused, naming it.
    (folder / "telephone.wav").unlink()
    with pytest.raises(ValueError, match=r"soundspaces_sounds\.json: no wav file for \['telephone'\] in 'unheard'"):
        SoundBank.from_folder(folder, split_file="soundspaces")


def test_split_file_rest_entry(tmp_path: Path) -> None:
    folder = _wav_folder(tmp_path / "wavs", ["a", "b", "c"])
    split = tmp_path / "split.json"
    split.write_text(json.dumps({"val": ["a"], "heard": "*"}))
    bank = SoundBank.from_folder(folder, split_file=split)
    assert (bank.names("heard"), bank.names("val"), bank.names("unheard")) == (["b", "c"], ["a"], [])
    split.write_text(json.dumps({"val": "*", "heard": "*"}))
    with pytest.raises(ValueError, match=r"only one split may be '\*'"):
        SoundBank.from_folder(folder, split_file=split)


# ---------------------------------------------------------------------- the round trip
def _play_oracle(env: AudioGoalEnv, episode: Episode) -> tuple[list, list, dict]:
    obs, info = env.reset(options={"episode": episode})
    frames, poses = [obs], [(info["agent_node"], info["source_node"], info["agent_heading"])]
    while True:
        obs, _, terminated, truncated, info = env.step(env.oracle_action())
        frames.append(obs)
        poses.append((info["agent_node"], info["source_node"], info["agent_heading"]))
        if terminated or truncated:
            return frames, poses, info


@pytest.mark.slow
def test_round_trip_of_an_embedded_family(tmp_path: Path) -> None:
    source = EmbeddedSceneSource("replica_like")
    scene = source.scene("val", 0)
    sounds = SoundBank.default().names("val")
    rng = np.random.default_rng(11)
    originals = [sample_episode(rng, scene, 0, sounds, dynamic=False, complex_scenarios=None, episode_id=i,
                                split="val") for i in range(3)]
    before = AudioGoalEnv(source, split="val", sounds="val")
    runs = [_play_oracle(before, ep) for ep in originals]
    heard = {(agent, src) for _, poses, _ in runs for agent, src, _ in poses}

    export_soundspaces(source, tmp_path, splits=("val",), scenes=[0], episodes={"val": originals},
                       rir_pairs=lambda _scene: heard)
    reader = SoundSpacesSource(tmp_path, "replica")
    assert reader.splits() == {VAL: 1}
    back = reader.episodes(VAL)
    assert reader.episode_checks[VAL].mismatches == 0
    # The same episodes: only the split's name and n* (the file's num_action) are new.
    assert [dataclasses.replace(ep, split="val", optimal_actions=None) for ep in back] == originals
    for ep in back:
        pose = (ep.start_node, ep.start_heading, ep.source_node)
        assert ep.optimal_actions == shortest_path_action_count(scene, *pose)
        assert ep.optimal_actions >= count_optimal_actions(scene.neighbors, *pose)

    after = AudioGoalEnv(scenes=reader, split=VAL, sounds="val", episodes="fixed")
    for original, read, (frames, poses, info) in zip(originals, back, runs):
        frames_b, poses_b, info_b = _play_oracle(after, read)
        assert poses_b == poses  # the same trajectory
        for a, b in zip(frames, frames_b):  # the same observations (depth read back as float16)
            np.testing.assert_allclose(b["depth"], a["depth"], atol=1e-3)
            np.testing.assert_allclose(b["spectrogram"], a["spectrogram"], rtol=1e-4, atol=1e-4)
        assert info_b["is_success"] and info_b["num_actions"] == info["num_actions"]
        for key in ("spl", "dspl", "path_length", "geodesic_start"):
            assert info_b[key] == pytest.approx(info[key]), key
        # SNA with the file's n*: what the original scores with the same n*.
        n, optimal_actions = info_b["num_actions"], read.optimal_actions
        assert optimal_actions is not None  # the file's num_action
        assert info_b["sna"] == pytest.approx(optimal_actions / max(optimal_actions, n))
        same_optimal_actions = _play_oracle(before, dataclasses.replace(original, optimal_actions=optimal_actions))[2]
        assert info_b["sna"] == pytest.approx(same_optimal_actions["sna"])
        assert info_b["dsna"] == pytest.approx(same_optimal_actions["dsna"])
    assert sum(len(frames) for frames, _, _ in runs) > 15
    assert reader.scene(VAL, 0).missing_rirs == 0  # every step heard its exported RIR


# ---------------------------------------------------------------------- the guide's code
GUIDE = Path(__file__).resolve().parents[2] / "docs" / "guide" / "soundspaces.md"


def _guide_blocks() -> list[str]:
    import re

    return re.findall(r"^```python\n(.*?)^```", GUIDE.read_text(), re.S | re.M)


@pytest.mark.slow
def test_the_guide_s_python_blocks_run_on_a_data_folder(tmp_path: Path) -> None:
    """docs/guide/soundspaces.md's blocks, with its data folder a small export holding a
    test_multiple_unheard split of SoundSpaces sounds and a sounds/1s_all folder."""
    blocks = _guide_blocks()
    assert len(blocks) == 3
    root = tmp_path / "soundspaces"
    export_soundspaces(_Small(), root, splits=("val",), max_pairs=0, episodes_per_scene=2,
                       sounds=["telephone", "fan"], split_names={"val": "test_multiple_unheard"})
    spec = json.loads(split_file_path("soundspaces").read_text())
    _wav_folder(root / "sounds" / "1s_all", spec["val"] + spec["unheard"] + ["dog"])
    for block in blocks:
        code = block.replace("/data/soundspaces", str(root)).replace('"/tmp/ss"', repr(str(tmp_path / "ss")))
        namespace: dict = {}
        exec(compile(code, str(GUIDE), "exec"), namespace)  # the guide's own code
        env = namespace.get("env")
        if env is not None:
            env.close()
    assert (tmp_path / "ss" / "datasets" / "audionav" / "replica" / "v1" / "val_multiple_unheard").is_dir()
