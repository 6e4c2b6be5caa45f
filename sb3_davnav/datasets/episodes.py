"""AudioGoal episodes: sampling with SoundSpaces' filters, fixed evaluation sets, json.gz files.

They live with the scene sources (not with the env) because an episode set is dataset
content: SoundSpaces ships its episodes beside its scenes, the SoundSpaces reader reads them
and the exporter writes sampled sets; the env only replays or samples them.

An :class:`Episode` holds everything that decides an episode: scene, start node and heading,
source node, target sound, whether the source moves, the complex-scenario draw, and a seed
for the draws made during the episode (source motion, distractor audibility, SpecAugment).
Replaying an episode therefore gives the same observations and metrics. The complex
scenario's per-episode draws (second sound, distractor: thesis Algorithm 1) are made here
(:func:`draw_scenario`); its per-step draws are the env's (:mod:`sb3_davnav.envs.scenarios`).

Files follow SoundSpaces' episode format (``{"episodes": [...]}``, gzipped JSON) in Habitat
coordinates: a plan point ``(x, y)`` at height ``z`` is ``(x, z, -y)``; a heading ``h``
(degrees counter-clockwise from east) is the rotation by ``h - 90`` degrees about +Y (Habitat
agents face -Z), as an ``[x, y, z, w]`` quaternion. Each episode has exactly the keys of
habitat's ``NavigationEpisode``, which SoundSpaces builds with keyword-only fields (an unknown
key fails there): ``episode_id`` (a string), ``scene_id``, ``start_position``,
``start_rotation``, ``info``, ``goals`` (``[{position, radius}]``), ``start_room`` and
``shortest_paths`` (both null). ``info`` holds ``geodesic_distance`` (m), ``num_action`` (an
int, see :func:`shortest_path_action_count`) and ``sound`` (the file stem: SoundSpaces appends
``.wav``); the fields this package needs to replay an episode exactly (nodes, seed, motion,
complex scenario) sit under ``info["sb3_davnav"]``, which SoundSpaces never reads. Files of
earlier versions, with a top-level ``"sb3_davnav"`` key, are still read.

Split names. SoundSpaces names its episode splits ``train_telephone``, ``val_multiple``,
``test_multiple_unheard``...; :func:`split_role` reads the role (train, val or test) from the
name's first word, and everything that depends on a split's role (the size of a fixed set,
the env's default ``dynamic_fraction``) goes by it.
"""

from __future__ import annotations

import gzip
import itertools
import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sb3_davnav.common.errors import DataError
from sb3_davnav.common.files import atomic_open, read_gzip_bounded
from sb3_davnav.world.headings import heading_index, turns_between

if TYPE_CHECKING:  # pragma: no cover
    from sb3_davnav.datasets.base import SceneSource
    from sb3_davnav.world.scene import Scene

__all__ = [
    "EVAL_EPISODES",
    "MIN_GEODESIC_RATIO",
    "MIN_START_HOPS",
    "SPLIT_ROLES",
    "Episode",
    "EpisodeScenario",
    "ScenarioConfig",
    "draw_scenario",
    "episode_record",
    "fixed_set_size",
    "load_episodes",
    "make_episode_set",
    "own_record",
    "path_action_count",
    "read_json_gz",
    "read_num_action",
    "sample_episode",
    "save_episodes",
    "shortest_path_action_count",
    "shortest_path_action_range",
    "split_role",
    "write_json_gz",
]

EVAL_EPISODES: dict[str, int] = {"val": 500, "test": 1000}
SPLIT_ROLES = ("train", "val", "test")
MIN_START_HOPS = 4  # SoundSpaces: geodesic distance to the goal of at least 4 grid steps
MIN_GEODESIC_RATIO = 1.1  # ... and geodesic / euclidean above 1.1 where the scene allows
_RATIO_TRIES = 50


def split_role(split: str) -> str | None:
    """The role of a split name: ``"train"``, ``"val"`` or ``"test"`` for ``train``, ``val``,
    ``test`` and every name whose first ``_``-separated word is one of them (SoundSpaces'
    ``train_telephone``, ``val_multiple_unheard``, ``test_multiple_unheard``...); None for
    any other name."""
    head = str(split).split("_", 1)[0].lower()
    return head if head in SPLIT_ROLES else None


def fixed_set_size(split: str) -> int | None:
    """The size of a split's fixed evaluation set by its role (:func:`split_role`): 500 for
    a val split, 1000 for a test split, None for any other."""
    role = split_role(split)
    return EVAL_EPISODES.get(role) if role is not None else None


# ---------------------------------------------------------------------------- complex scenarios
@dataclass(frozen=True)
class ScenarioConfig:
    """The probabilities and mask sizes of the complex scenarios."""

    second_sound_probability: float = 0.5
    distractor_probability: float = 0.5
    distractor_audible_probability: float = 0.5
    frequency_mask: int = 12  # F, in spectrogram bins
    time_mask: int | None = None  # T, in frames; None = 32 at 44.1 kHz, 12 at 16 kHz

    def __post_init__(self) -> None:
        for name in ("second_sound_probability", "distractor_probability", "distractor_audible_probability"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"ScenarioConfig.{name} must be in [0, 1], got {value}")
        if self.frequency_mask < 0 or (self.time_mask is not None and self.time_mask < 0):
            raise ValueError("ScenarioConfig mask sizes must be >= 0")

    def time_mask_for(self, sample_rate: int) -> int:
        if self.time_mask is not None:
            return self.time_mask
        return 32 if sample_rate > 30000 else 12


@dataclass(frozen=True)
class EpisodeScenario:
    """What one episode's complex scenario drew: None where a part is off."""

    second_sound: str | None = None
    distractor_sound: str | None = None
    distractor_node: int | None = None

    def to_dict(self) -> dict:
        return {
            "second_sound": self.second_sound,
            "distractor_sound": self.distractor_sound,
            "distractor_node": self.distractor_node,
        }

    @classmethod
    def from_dict(cls, d: dict | None) -> EpisodeScenario:
        d = d or {}
        node = d.get("distractor_node")
        return cls(d.get("second_sound"), d.get("distractor_sound"), None if node is None else int(node))


def draw_scenario(
    rng: np.random.Generator,
    config: ScenarioConfig,
    sounds: list[str],
    target: str,
    num_nodes: int,
    agent_node: int,
    source_node: int,
) -> EpisodeScenario:
    """Draw an episode's second sound and distractor from ``sounds`` (the split's sounds)."""
    others = [s for s in sounds if s != target]
    second = None
    if others and rng.random() < config.second_sound_probability:
        second = others[int(rng.integers(len(others)))]
    distractor_sound = distractor_node = None
    if rng.random() < config.distractor_probability:
        pool = [s for s in others if s != second]
        nodes = [n for n in range(num_nodes) if n not in (agent_node, source_node)]
        if pool and nodes:
            distractor_sound = pool[int(rng.integers(len(pool)))]
            distractor_node = int(nodes[int(rng.integers(len(nodes)))])
    return EpisodeScenario(second, distractor_sound, distractor_node)


# ---------------------------------------------------------------------------- episodes
@dataclass(frozen=True)
class Episode:
    """One AudioGoal episode. Nodes index ``scene.positions``; headings are degrees."""

    episode_id: int
    scene_index: int
    start_node: int
    start_heading: int
    source_node: int
    sound: str
    dynamic: bool
    seed: int
    scenario: EpisodeScenario | None = None
    split: str = "train"
    extra: dict = field(default_factory=dict, compare=False)
    #: n*, the dataset's action count for SNA (SoundSpaces' ``info.num_action``); None: the
    #: env counts the fewest actions itself (:func:`~sb3_davnav.envs.metrics.count_optimal_actions`).
    optimal_actions: int | None = None


def sample_episode(
    rng: np.random.Generator,
    scene: Scene,
    scene_index: int,
    sounds: Sequence[str],
    *,
    dynamic: bool,
    complex_scenarios: ScenarioConfig | None,
    episode_id: int = 0,
    split: str = "train",
    min_hops: int = MIN_START_HOPS,
    max_hops: int | None = None,
) -> Episode:
    """Draw an episode in ``scene``: a start and a source node at least ``min_hops`` (four,
    SoundSpaces' filter) grid steps apart by geodesic, and at most ``max_hops`` when given (a
    training curriculum), with geodesic/euclidean above 1.1 when such a pair is found within
    a few tries (small open rooms may have none), a random start heading and target sound.
    When a start has no node in range, the farthest nodes within range of it are taken."""
    hops = scene.hops
    n = scene.num_nodes
    best: tuple[int, int] | None = None
    for _attempt in range(_RATIO_TRIES):
        start = int(rng.integers(n))
        row = hops[start]
        in_range = row >= min_hops
        if max_hops is not None:
            in_range &= row <= max_hops
        far = np.flatnonzero(in_range)
        if len(far) == 0:
            reachable = row if max_hops is None else np.where(row <= max_hops, row, -1)
            far = np.flatnonzero(reachable == reachable.max())
        source = int(far[rng.integers(len(far))])
        if best is None:
            best = (start, source)
        euclid = scene.euclidean_distance(start, source)
        if euclid > 0 and hops[start, source] * scene.grid_size / euclid > MIN_GEODESIC_RATIO:
            best = (start, source)
            break
    assert best is not None
    start, source = best
    heading = int(90 * rng.integers(4))
    sound = str(sounds[int(rng.integers(len(sounds)))])
    scenario = None
    if complex_scenarios is not None:
        scenario = draw_scenario(rng, complex_scenarios, list(sounds), sound, n, start, source)
    return Episode(
        episode_id=int(episode_id),
        scene_index=int(scene_index),
        start_node=start,
        start_heading=heading,
        source_node=source,
        sound=sound,
        dynamic=bool(dynamic),
        seed=int(rng.integers(2**31 - 1)),
        scenario=scenario,
        split=split,
    )


def make_episode_set(
    source: SceneSource,
    split: str,
    sounds: Sequence[str],
    *,
    num_episodes: int | None = None,
    seed: int = 0,
    dynamic: bool = False,
    complex_scenarios: ScenarioConfig | None = None,
) -> list[Episode]:
    """The fixed evaluation set of ``split``: ``num_episodes`` (default 500 for a val split,
    1000 for a test split, by :func:`split_role`: ``test_multiple_unheard`` is a test split)
    spread round-robin over the split's scenes, decided by ``seed`` alone."""
    if num_episodes is None:
        size = fixed_set_size(split)
        if size is None:
            raise ValueError(
                f"num_episodes is required for split {split!r}: fixed sets have a default size only "
                f"on val splits ({EVAL_EPISODES['val']}) and test splits ({EVAL_EPISODES['test']}), "
                "named val..., test... (val_multiple, test_telephone...)"
            )
        num_episodes = size
    count = source.count(split)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xE7A1, int(dynamic), count]))
    episodes = []
    for i in range(int(num_episodes)):
        index = i % count
        episodes.append(
            sample_episode(
                rng,
                source.scene(split, index),
                index,
                sounds,
                dynamic=dynamic,
                complex_scenarios=complex_scenarios,
                episode_id=i,
                split=split,
            )
        )
    return episodes


def _quaternion(heading_deg: float) -> list[float]:
    theta = math.radians(heading_deg - 90.0)
    return [0.0, math.sin(theta / 2), 0.0, math.cos(theta / 2)]


def _heading(quaternion: Sequence[float]) -> int:
    _, y, _, w = quaternion
    theta = math.degrees(2 * math.atan2(y, w))
    return int(round((theta + 90.0) / 90.0)) % 4 * 90


# ---------------------------------------------------------------------------- action counts
# _TURNS[q][m]: the 90-degree turns from heading index q to m.
_TURNS = tuple(tuple(turns_between(q, m) for m in range(4)) for q in range(4))
def _move_heading(scene: Scene, a: int, b: int) -> int:
    row = scene.neighbors[int(a)]
    for q in range(4):
        if int(row[q]) == int(b):
            return q
    raise ValueError(f"path step {a} -> {b} is not an edge of {scene.name}")


def path_action_count(scene: Scene, path: Sequence[int], start_heading: float) -> int:
    """The primitive actions that walk ``path`` (node indices, start and goal included) from
    ``start_heading`` and stop: before each move the fewest 90-degree turns to face the next
    node (two for a reversal), then one MOVE_FORWARD; one STOP at the end. A one-node path
    costs 1."""
    if not len(path):
        raise ValueError("path must hold at least the start node")
    q = heading_index(start_heading, "start_heading")
    count = 1
    for a, b in itertools.pairwise(path):
        move = _move_heading(scene, a, b)
        count += turns_between(q, move) + 1
        q = move
    return count


def shortest_path_action_count(scene: Scene, start: int, start_heading: float, goal: int) -> int:
    """SoundSpaces' ``num_action``, as this package writes it: :func:`path_action_count` along
    one shortest path, :meth:`~sb3_davnav.world.scene.Scene.shortest_path`'s (the
    deterministic path whose ties go to the lowest heading index: east, north, west, south).

    SoundSpaces counted along the one path networkx's ``shortest_path`` gave it, turns + forwards +
    STOP in the same way, not along the path with the fewest turns: its ``num_action`` may exceed
    the least action count (one real Replica episode says 22 where the least count is 21), and
    so may this count. :func:`shortest_path_action_range` gives the range over all shortest paths."""
    path = scene.shortest_path(int(start), int(goal))
    if not path:
        raise ValueError(f"node {goal} cannot be reached from node {start} in {scene.name}")
    return path_action_count(scene, path, start_heading)


def shortest_path_action_range(
    scene: Scene, start: int, start_heading: float, goal: int
) -> tuple[int, int] | None:
    """The fewest and the most actions (turns + forwards + STOP, as :func:`path_action_count`
    counts them) over every shortest path from ``start`` facing ``start_heading`` to ``goal``;
    None when ``goal`` is unreachable. A dataset's ``num_action`` counted along one shortest
    path lies in this range."""
    hops = scene.hops
    to_goal = hops[int(goal)]
    total = int(to_goal[int(start)])
    q0 = heading_index(start_heading, "start_heading")
    if total < 0:
        return None
    if total == 0:
        return (1, 1)
    from_start = hops[int(start)]
    on_path = np.flatnonzero((from_start >= 0) & (to_goal >= 0) & (from_start + to_goal == total))
    on_path = on_path[np.argsort(to_goal[on_path], kind="stable")]
    rows = scene.neighbors[on_path].tolist()
    depth = to_goal.tolist()
    # low[node][q], high[node][q]: the fewest / most actions from standing on node facing q to
    # the STOP on goal, over the moves that bring it one hop nearer.
    low: dict[int, list[int]] = {int(goal): [1, 1, 1, 1]}
    high: dict[int, list[int]] = {int(goal): [1, 1, 1, 1]}
    for node, row in zip(on_path.tolist(), rows):
        d = depth[node]
        if d == 0:
            continue
        moves = [(m, low[v], high[v]) for m, v in enumerate(row) if v >= 0 and depth[v] == d - 1]
        low[node] = [1 + min(t[m] + lo[m] for m, lo, _ in moves) for t in _TURNS]
        high[node] = [1 + max(t[m] + hi[m] for m, _, hi in moves) for t in _TURNS]
    return low[int(start)][q0], high[int(start)][q0]


# ---------------------------------------------------------------------------- files
def _habitat_point(scene: Scene, node: int) -> list[float]:
    """A node's position in Habitat coordinates: the scene's own Habitat points where it has
    them (a scene read from SoundSpaces data), else ``(x, 0, -y)`` on the floor y = 0."""
    points = getattr(scene, "habitat_points", None)
    if points is not None:
        return [float(v) for v in points[int(node)]]
    x, y = scene.positions[int(node)]
    return [float(x), 0.0, float(-y)]


def episode_record(ep: Episode, scene: Scene, scene_id: str | None = None) -> dict:
    """The SoundSpaces 1.0 record of ``ep`` in ``scene`` (the keys of the module docstring,
    no other top-level key). ``scene_id`` defaults to ``scene.name``; ``info.num_action`` is
    ``ep.optimal_actions`` when set, else :func:`shortest_path_action_count`."""
    num_action = ep.optimal_actions
    if num_action is None:
        num_action = shortest_path_action_count(scene, ep.start_node, ep.start_heading, ep.source_node)
    return {
        "episode_id": str(ep.episode_id),
        "scene_id": scene.name if scene_id is None else str(scene_id),
        "start_position": _habitat_point(scene, ep.start_node),
        "start_rotation": _quaternion(ep.start_heading),
        "info": {
            "geodesic_distance": scene.geodesic_distance(ep.start_node, ep.source_node),
            "num_action": int(num_action),
            "sound": ep.sound,
            "sb3_davnav": {
                "split": ep.split,
                "scene_index": ep.scene_index,
                "start_node": ep.start_node,
                "start_heading": ep.start_heading,
                "source_node": ep.source_node,
                "dynamic": ep.dynamic,
                "seed": ep.seed,
                "scenario": None if ep.scenario is None else ep.scenario.to_dict(),
                "optimal_actions": ep.optimal_actions,
            },
        },
        "goals": [{"position": _habitat_point(scene, ep.source_node), "radius": 1e-5}],
        "start_room": None,
        "shortest_paths": None,
    }


def write_json_gz(data: dict, path: str | os.PathLike) -> None:
    """Write ``data`` as gzipped JSON, atomically (mtime 0: the same data, the same bytes)."""
    with atomic_open(path) as raw, gzip.GzipFile(fileobj=raw, mode="wb", mtime=0) as f:
        f.write(json.dumps(data).encode())


def save_episodes(
    episodes: Sequence[Episode],
    path: str | os.PathLike,
    source: SceneSource,
    scene_id: Callable[[Scene], str] | None = None,
) -> None:
    """Write episodes to ``path`` (``.json.gz``) in SoundSpaces' format (:func:`episode_record`),
    atomically. ``scene_id(scene)`` gives each episode's ``scene_id`` (default the scene's name,
    which :meth:`SceneSource.locate` reads back)."""
    items = []
    for ep in episodes:
        scene = source.scene(ep.split, ep.scene_index)
        items.append(episode_record(ep, scene, None if scene_id is None else scene_id(scene)))
    write_json_gz({"episodes": items}, path)


def read_json_gz(path: str | os.PathLike) -> dict:
    """A gzipped JSON episode file (bounded: :func:`~sb3_davnav.common.files.read_gzip_bounded`)
    holding an ``episodes`` list; a :class:`DataError` naming the file otherwise."""
    try:
        data = json.loads(read_gzip_bounded(path))
    except (OSError, EOFError, json.JSONDecodeError, UnicodeDecodeError, RecursionError) as err:
        raise DataError(f"episode file {path} is not gzipped JSON: {err}") from err
    if not isinstance(data, dict) or not isinstance(data.get("episodes"), list):
        raise DataError(f"episode file {path} has no 'episodes' list")
    return data


def own_record(item: dict) -> dict | None:
    """This package's record of an episode item (``info["sb3_davnav"]``, or the top-level
    ``"sb3_davnav"`` key of files of earlier versions), None for a plain SoundSpaces item."""
    info = item.get("info")
    own = info.get("sb3_davnav") if isinstance(info, dict) else None
    if own is None:
        own = item.get("sb3_davnav")
    return own


def read_num_action(value: object, where: str) -> int | None:
    """``info.num_action`` as an int (an integral float is accepted); None when absent."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value) or value < 1:
        raise DataError(f"{where}: info.num_action must be an integer >= 1 (SNA's n*), got {value!r}")
    return int(value)


def load_episodes(path: str | os.PathLike, source: SceneSource | None = None) -> list[Episode]:
    """Read episodes written by :func:`save_episodes`, or plain SoundSpaces episodes (then
    ``source`` maps positions to nodes and ``scene_id`` must name one of its scenes). With a
    :class:`~sb3_davnav.datasets.soundspaces.SoundSpacesSource` the file is read by its
    strict reader (:meth:`~sb3_davnav.datasets.soundspaces.SoundSpacesSource.read_episode_file`)."""
    path = Path(path)
    strict = getattr(source, "read_episode_file", None)
    if callable(strict):
        return list(strict(path))
    data = read_json_gz(path)
    episodes = []
    for i, item in enumerate(data["episodes"]):
        if not isinstance(item, dict):
            raise DataError(f"episode {i} of {path} must be a JSON object, got {type(item).__name__}")
        try:
            info = item.get("info") or {}
            own = own_record(item)
            if own is not None:
                scenario = own.get("scenario")
                optimal_actions = own.get("optimal_actions")
                episodes.append(
                    Episode(
                        episode_id=int(item["episode_id"]),
                        scene_index=int(own["scene_index"]),
                        start_node=int(own["start_node"]),
                        start_heading=int(own["start_heading"]),
                        source_node=int(own["source_node"]),
                        sound=str(own.get("sound", info.get("sound"))),
                        dynamic=bool(own["dynamic"]),
                        seed=int(own["seed"]),
                        scenario=None if scenario is None else EpisodeScenario.from_dict(scenario),
                        split=str(own["split"]),
                        optimal_actions=None if optimal_actions is None else int(optimal_actions),
                    )
                )
                continue
            if source is None:
                raise ValueError("a scene source is needed to read plain SoundSpaces episodes")
            split, index = source.locate(item["scene_id"])
            scene = source.scene(split, index)
            start_h, goal_h = item["start_position"], item["goals"][0]["position"]
            episodes.append(
                Episode(
                    episode_id=int(item["episode_id"]),
                    scene_index=index,
                    start_node=scene.nearest_node(start_h[0], -start_h[2]),
                    start_heading=_heading(item["start_rotation"]),
                    source_node=scene.nearest_node(goal_h[0], -goal_h[2]),
                    sound=os.path.splitext(str(info["sound"]))[0],
                    dynamic=False,
                    seed=int(item["episode_id"]),
                    split=split,
                    optimal_actions=read_num_action(info.get("num_action"), f"episode {i} of {path}"),
                )
            )
        except (KeyError, TypeError, IndexError, AttributeError, ValueError) as err:
            if isinstance(err, DataError):
                raise
            raise DataError(f"episode {i} of {path} is malformed: missing or bad field {err}") from err
    return episodes
