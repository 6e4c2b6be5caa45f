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

Files follow SoundSpaces' episode format (``{"episodes": [...]}``, gzipped JSON, with
``episode_id, scene_id, start_position, start_rotation, goals, info``) in Habitat
coordinates: a plan point ``(x, y)`` at height ``z`` is ``(x, z, -y)``; a heading ``h``
(degrees counter-clockwise from east) is the rotation by ``h - 90`` degrees about +Y (Habitat
agents face -Z), as an ``[x, y, z, w]`` quaternion. The fields this package needs to replay an
episode exactly are stored under the extra key ``"sb3_davnav"``.
"""

from __future__ import annotations

import gzip
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sb3_davnav.common.errors import DataError
from sb3_davnav.common.files import atomic_open, read_gzip_bounded

if TYPE_CHECKING:  # pragma: no cover
    from sb3_davnav.datasets.base import SceneSource
    from sb3_davnav.world.scene import Scene

__all__ = [
    "Episode",
    "EpisodeScenario",
    "ScenarioConfig",
    "draw_scenario",
    "sample_episode",
    "make_episode_set",
    "save_episodes",
    "load_episodes",
    "read_json_gz",
    "EVAL_EPISODES",
    "MIN_START_HOPS",
    "MIN_GEODESIC_RATIO",
]

EVAL_EPISODES: dict[str, int] = {"val": 500, "test": 1000}
MIN_START_HOPS = 4  # SoundSpaces: geodesic distance to the goal of at least 4 grid steps
MIN_GEODESIC_RATIO = 1.1  # ... and geodesic / euclidean above 1.1 where the scene allows
_RATIO_TRIES = 50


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
    """The fixed evaluation set of ``split``: ``num_episodes`` (default 500 for val, 1000 for
    test) spread round-robin over the split's scenes, decided by ``seed`` alone."""
    if num_episodes is None:
        if split not in EVAL_EPISODES:
            raise ValueError(
                f"num_episodes is required for split {split!r}; the fixed sets are {EVAL_EPISODES}"
            )
        num_episodes = EVAL_EPISODES[split]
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


def save_episodes(
    episodes: Sequence[Episode], path: str | os.PathLike, source: SceneSource
) -> None:
    """Write episodes to ``path`` (``.json.gz``) in SoundSpaces' format, atomically."""
    items = []
    for ep in episodes:
        scene = source.scene(ep.split, ep.scene_index)
        sx, sy = scene.positions[ep.start_node]
        gx, gy = scene.positions[ep.source_node]
        items.append(
            {
                "episode_id": str(ep.episode_id),
                "scene_id": scene.name,
                "start_position": [float(sx), 0.0, float(-sy)],
                "start_rotation": _quaternion(ep.start_heading),
                "goals": [{"position": [float(gx), 0.0, float(-gy)], "radius": 1e-5}],
                "info": {
                    "geodesic_distance": scene.geodesic_distance(ep.start_node, ep.source_node),
                    "num_action": None,
                    "sound": ep.sound + ".wav",
                },
                "sb3_davnav": {
                    "split": ep.split,
                    "scene_index": ep.scene_index,
                    "start_node": ep.start_node,
                    "start_heading": ep.start_heading,
                    "source_node": ep.source_node,
                    "sound": ep.sound,
                    "dynamic": ep.dynamic,
                    "seed": ep.seed,
                    "scenario": None if ep.scenario is None else ep.scenario.to_dict(),
                },
            }
        )
    with atomic_open(path) as raw, gzip.GzipFile(fileobj=raw, mode="wb", mtime=0) as f:
        f.write(json.dumps({"episodes": items}).encode())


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


def load_episodes(path: str | os.PathLike, source: SceneSource | None = None) -> list[Episode]:
    """Read episodes written by :func:`save_episodes`, or plain SoundSpaces episodes (then
    ``source`` maps positions to nodes and ``scene_id`` must name one of its scenes)."""
    path = Path(path)
    data = read_json_gz(path)
    episodes = []
    for i, item in enumerate(data["episodes"]):
        if not isinstance(item, dict):
            raise DataError(f"episode {i} of {path} must be a JSON object, got {type(item).__name__}")
        try:
            own = item.get("sb3_davnav")
            if own is not None:
                scenario = own.get("scenario")
                episodes.append(
                    Episode(
                        episode_id=int(item["episode_id"]),
                        scene_index=int(own["scene_index"]),
                        start_node=int(own["start_node"]),
                        start_heading=int(own["start_heading"]),
                        source_node=int(own["source_node"]),
                        sound=str(own["sound"]),
                        dynamic=bool(own["dynamic"]),
                        seed=int(own["seed"]),
                        scenario=None if scenario is None else EpisodeScenario.from_dict(scenario),
                        split=str(own["split"]),
                    )
                )
                continue
            if source is None:
                raise ValueError("a scene source is needed to read plain SoundSpaces episodes")
            split, index = source.locate(item["scene_id"])
            scene = source.scene(split, index)
            start_h, goal_h = item["start_position"], item["goals"][0]["position"]
            if hasattr(scene, "node_from_habitat"):  # real scenes have their own origin
                start, goal = scene.node_from_habitat(start_h), scene.node_from_habitat(goal_h)
            else:
                start = scene.nearest_node(start_h[0], -start_h[2])
                goal = scene.nearest_node(goal_h[0], -goal_h[2])
            episodes.append(
                Episode(
                    episode_id=int(item["episode_id"]),
                    scene_index=index,
                    start_node=start,
                    start_heading=_heading(item["start_rotation"]),
                    source_node=goal,
                    sound=os.path.splitext(str(item["info"]["sound"]))[0],
                    dynamic=False,
                    seed=int(item["episode_id"]),
                    split=split,
                )
            )
        except (KeyError, TypeError, IndexError, AttributeError) as err:
            raise DataError(f"episode {i} of {path} is malformed: missing or bad field {err}") from err
    return episodes
