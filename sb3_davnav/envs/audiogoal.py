"""AudioGoalEnv: walk to a (possibly moving) sound source and stop on it.

The task of SoundSpaces' AudioGoal benchmark and of DAV-Nav's dynamic variant, as a
Gymnasium env with Dict observations:

* ``depth``: float32 (128, 128, 1) in [0, 1], perpendicular depth / 10 m.
* ``spectrogram``: float32 (65, T, 2), the binaural log-magnitude spectrogram of what the
  agent hears this step (T = 69 at 44.1 kHz, 26 at 16 kHz).

Raw actions ``Discrete(4)`` (:mod:`.actions`): STOP, MOVE_FORWARD, TURN_LEFT (+90 degrees),
TURN_RIGHT. Success is STOP on the source's *current* node. The reward per primitive step is
:mod:`.reward`'s (its formula and the thesis's terms are there); it never enters the metrics.

Episodes end on STOP (terminated) or after ``max_episode_steps`` primitive steps
(truncated). Every step's ``info`` holds the episode's metrics so far (see :mod:`.metrics`):
the values on the last step are the episode's, whichever wrapper ended it (``gym.make``
consumes a ``max_episode_steps`` kwarg itself and applies a ``TimeLimit``; the metrics are
there all the same). They cost a few microseconds: n* is computed once per episode.

Map observations and waypoint actions are wrappers (:mod:`.wrappers`); the env's kwargs
``action_space``, ``waypoint_grid`` and ``maps`` compose them when made through
``gymnasium.make``.

"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from sb3_davnav.common.caching import release_freed_memory
from sb3_davnav.common.errors import InputError, InputTypeError
from sb3_davnav.common.validation import check_action, check_choice, check_int
from sb3_davnav.datasets.base import SceneSource
from sb3_davnav.datasets.episodes import (
    Episode,
    EpisodeScenario,
    ScenarioConfig,
    make_episode_set,
    sample_episode,
)
from sb3_davnav.envs import arguments
from sb3_davnav.envs.actions import ACTION_NAMES, MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT
from sb3_davnav.envs.metrics import EpisodeRecorder, count_optimal_actions
from sb3_davnav.envs.motion import MovingSource
from sb3_davnav.envs.oracle import raw_oracle_action
from sb3_davnav.envs.reward import (
    RAW_REWARD_SCALE,
    SLACK_REWARD,
    SUCCESS_REWARD,
    WRONG_STOP_REWARD,
    progress_reward,
    stop_reward,
)
from sb3_davnav.envs.scenarios import spec_augment
from sb3_davnav.world.scene import Scene
from sb3_davnav.world.sound_augment import AudioAugmentation, EpisodeAudio
from sb3_davnav.world.sound_families import FAMILY_SEED

__all__ = ["AudioGoalEnv", "bare_env"]

# The stream of the pitch draws, apart from the episode's own (motion, scenarios).
_PITCH_STREAM = 0x50_49_54_43_48

# The bound of max_episode_steps: an episode's trajectory and metrics grow with its steps.
MAX_EPISODE_STEPS = 100_000


# ---------------------------------------------------------------------------- the env's arguments
class AudioGoalEnv(gym.Env):
    """The AudioGoal task on the embedded simulator or any :class:`SceneSource`.

    :param scenes: ``"replica_like"``, ``"mp3d_like"`` or a :class:`SceneSource`.
    :param split: scene split, ``"train"``, ``"val"`` or ``"test"``.
    :param sounds: ``"heard"``, ``"val"``, ``"unheard"`` (the default bank's splits), a
        folder of ``.wav`` files (a path; read once per process, with ``sound_split_file``
        when given) or a :class:`~sb3_davnav.world.sounds.SoundBank`; for a folder or a bank
        ``sound_split`` picks the split.
    :param sound_fold: which sound-class fold the splits are (0-4; each class is unheard in
        exactly one fold, :func:`~sb3_davnav.world.sounds.fold_classes`), or ``"classic"``
        (None, the default: the split of seed 0). Not with a SoundBank (a bank has its own).
    :param dynamic: whether sources move (the ``DynamicAudioGoal-v0`` id sets it).
    :param dynamic_fraction: share of episodes with a moving source when ``dynamic``; default
        0.5 on a training split (the thesis trains on a 50/50 mix) and 1.0 on any other. A
        split is a training split by its name's first word (:func:`~sb3_davnav.datasets.episodes.split_role`):
        ``train`` and SoundSpaces' ``train_telephone``, ``train_multiple`` alike.
    :param move_probability: chance that a moving source advances after an agent step (0.3).
    :param complex_scenarios: second sound, distractor and SpecAugment (thesis 5.3); True or a
        :class:`ScenarioConfig`.
    :param action_space: a wrapper kwarg; on the bare env only the default ``"raw"`` is valid
        (``gymnasium.make`` applies the wrappers).
    :param waypoint_grid: a wrapper kwarg; only the default 3 on the bare env.
    :param maps: a wrapper kwarg; only the default ``()`` on the bare env.
    :param max_episode_steps: primitive steps before the episode is truncated (500).
    :param reward_scale: weight of the geodesic progress term (default 1.0).
    :param slack_reward: reward of every primitive step (the thesis's -0.01).
    :param success_reward: reward of a successful STOP (the thesis's 10).
    :param wrong_stop_reward: reward of a STOP off the source's node (0 in the thesis; a
        training recipe may make it negative).
    :param start_hops: ``(low, high)`` geodesic hops between start and source for *sampled*
        episodes (a training curriculum; ``high`` None for no bound); default
        ``(4, None)``, SoundSpaces' filter. Fixed evaluation sets never use it.
    :param pitch_range: ``(low, high)``, a training augmentation against sounds of unheard
        classes: each episode's target sound is played faster or slower by a factor drawn
        log-uniformly from the range (read to two decimals), which scales every frequency in
        it (:meth:`SoundBank.pitched`); None (the default) plays the sounds as they are. Drawn
        from the episode's seed on a stream of its own, so episodes still replay exactly and
        motion draws do not move. Training-only: evaluation envs never get it.
    :param gain_range: ``(low, high)`` dB, a training augmentation: one level per episode
        (uniform in the range) on the spectrogram, both ears alike
        (:mod:`sb3_davnav.world.sound_augment`). None (the default) off.
    :param tilt_range: ``(low, high)`` dB per octave, a training augmentation: one smooth
        spectral tilt per episode, both ears alike. None (the default) off.
    :param noise_snr_range: ``(low, high)`` dB, a training augmentation: diffuse pink noise at
        one signal-to-noise ratio per episode, relative to each step's received audio; its
        ears by ``noise_ears`` (``"same"`` noise in both, or ``"independent"``). None off.
        The three draw from the episode's seed, each on a stream of its own, change only the
        ``spectrogram`` observation (not the acoustic map) and are training-only, as
        ``pitch_range`` is.
    :param sound_classes: the number of *training* sound classes (1-1000) of a diverse
        procedural bank (:meth:`SoundBank.procedural`, :mod:`sb3_davnav.world.sound_families`):
        the fold's hand-made heard classes (a seeded subset when fewer) and generated families
        for the rest; val and unheard hold the fold's hand-made classes and a few generated
        families, the same for every number. None (the default): the hand-made bank. Only
        with ``sounds`` a split name. ``sound_family_seed`` (0) seeds the families.
    :param episodes: None to sample episodes, ``"fixed"`` for the split's fixed evaluation set
        (replayed in order: see :meth:`fixed_episode_set`), or a list of :class:`Episode`.
    :param episode_seed: the seed of the fixed evaluation set.
    :param render_mode: None or ``"rgb_array"`` (top-down view with paths).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}  # noqa: RUF012  # Gymnasium declares it so

    def __init__(
        self,
        scenes: str | SceneSource = "replica_like",
        split: str = "train",
        sounds: Any = "heard",
        *,
        dynamic: bool = False,
        dynamic_fraction: float | None = None,
        move_probability: float = 0.3,
        complex_scenarios: bool | ScenarioConfig = False,
        action_space: str = "raw",
        waypoint_grid: int = 3,
        maps: Sequence[str] = (),
        max_episode_steps: int = 500,
        reward_scale: float = RAW_REWARD_SCALE,
        slack_reward: float = SLACK_REWARD,
        success_reward: float = SUCCESS_REWARD,
        wrong_stop_reward: float = WRONG_STOP_REWARD,
        start_hops: Sequence[int | None] | None = None,
        pitch_range: Sequence[float] | None = None,
        gain_range: Sequence[float] | None = None,
        tilt_range: Sequence[float] | None = None,
        noise_snr_range: Sequence[float] | None = None,
        noise_ears: str = "same",
        episodes: str | Sequence[Episode] | None = None,
        episode_seed: int = 0,
        sound_split: str = "heard",
        sound_split_file: str | None = None,
        sound_split_rule: str = "classes",
        sound_fold: int | str | None = None,
        sound_classes: int | None = None,
        sound_family_seed: int = FAMILY_SEED,
        render_mode: str | None = None,
    ) -> None:
        super().__init__()
        scenes = arguments.scene_source(scenes)
        self.scene_source: SceneSource = scenes
        self.split = check_choice("split", split, list(scenes.splits()))
        self._num_scenes = scenes.count(split)
        if self._num_scenes < 1:
            raise ValueError(f"split {split!r} of {scenes.name} has no scene")

        self.bank, self.sound_split = arguments.sound_bank(
            sounds, sound_split, sound_split_file, sound_split_rule, sound_fold, sound_classes, sound_family_seed
        )
        self.sound_fold: int | str = self.bank.fold
        self.sound_names: list[str] = list(self.bank.names(self.sound_split))

        arguments.check_bare_env(action_space, waypoint_grid, maps)
        self.max_episode_steps = check_int("max_episode_steps", max_episode_steps, 1, MAX_EPISODE_STEPS)  # primitive
        self.render_mode = check_choice("render_mode", render_mode, [None, *self.metadata["render_modes"]])
        self.dynamic = bool(dynamic)
        self.dynamic_fraction = arguments.dynamic_fraction(dynamic_fraction, self.dynamic, split)
        self.move_probability = arguments.check_probability("move_probability", move_probability)
        self.scenario_config = arguments.scenario_config(complex_scenarios)
        self.reward_scale, self.slack_reward, self.success_reward, self.wrong_stop_reward = arguments.rewards(
            reward_scale, slack_reward, success_reward, wrong_stop_reward
        )
        self.start_hops = arguments.check_start_hops(start_hops)
        self.pitch_range = arguments.check_pitch_range(pitch_range)
        self.pitch = 1.0  # the current episode's pitch factor
        self.augmentation = AudioAugmentation.check(gain_range, tilt_range, noise_snr_range, noise_ears)
        self.episode_audio: EpisodeAudio | None = None  # the current episode's augmentation draws
        self._frame_shape: tuple[int, int] | None = None  # of render(), found on first use

        self.episode_seed = check_int("episode_seed", episode_seed, 0, 2**32 - 1)
        self._episodes = self._episode_list(episodes)
        self._episode_cursor = 0

        self.sample_rate = int(scenes.sample_rate)
        self.observation_space = arguments.observation_space(self.sample_rate)
        self.action_space = spaces.Discrete(4)
        self._rng = np.random.default_rng()
        self._scene: Scene | None = None
        self._done: bool | None = None  # None: never reset
        self.episode: Episode | None = None
        # Called with the env after reset and after every primitive step (the maps of the
        # wrappers follow the agent through them, also between waypoint decisions).
        self.step_hooks: list[Callable[[AudioGoalEnv], None]] = []

    def _episode_list(self, episodes: str | Sequence[Episode] | None) -> list[Episode] | None:
        """The episodes the env replays: its fixed set for ``"fixed"``, those given, or None to sample."""
        checked = arguments.check_episodes(episodes)
        return self.fixed_episode_set() if isinstance(checked, str) else checked

    def fixed_episode_set(self, num_episodes: int | None = None) -> list[Episode]:
        """The first ``num_episodes`` of this env's fixed evaluation set (all of it by
        default): what ``episodes="fixed"`` replays.

        Where the scene source ships the split's episodes (SoundSpaces' episode files:
        :meth:`SceneSource.fixed_episodes`, on any split name, ``test_telephone``,
        ``test_multiple_unheard``...) and they are of this env's task (moving sources and
        complex scenarios or not), they are the set, with the sounds they name. Otherwise the
        set is drawn: 500 episodes on a val split, 1000 on a test split (by the name's first
        word), decided by the split, the sounds, the task, the scenarios and ``episode_seed``
        alone."""
        shipped = self.scene_source.fixed_episodes(self.split)
        if shipped and any(ep.dynamic for ep in shipped) == (self.dynamic_fraction > 0) and \
                any(ep.scenario is not None for ep in shipped) == (self.scenario_config is not None):
            missing = next((ep for ep in shipped if ep.sound not in self.bank), None)
            if missing is not None:
                raise InputError(
                    f"episode {missing.episode_id} of {self.scene_source.name}/{self.split} plays sound "
                    f"{missing.sound!r}, which the sound bank ({self.bank.description}) lacks: pass "
                    "sounds=<the folder of the dataset's sounds> (SoundSpaces' sounds/1s_all)"
                )
            return list(shipped if num_episodes is None else shipped[: check_int("num_episodes", num_episodes, 1)])
        return make_episode_set(
            self.scene_source,
            self.split,
            self.sound_names,
            num_episodes=num_episodes,
            seed=self.episode_seed,
            dynamic=self.dynamic_fraction > 0,
            complex_scenarios=self.scenario_config,
        )

    # ------------------------------------------------------------------ episode state
    @property
    def scene(self) -> Scene:
        if self._scene is None:
            raise RuntimeError("call reset() before using the env")
        return self._scene

    def _next_episode(self, options: dict | None) -> Episode:
        if options is not None and not isinstance(options, dict):
            raise InputTypeError(f"reset options must be a dict (or None), got {options!r}")
        unknown = sorted(set(options or {}) - {"episode"}, key=str)
        if unknown:
            raise InputError(f"unknown reset option(s) {', '.join(map(repr, unknown))}; allowed: 'episode'")
        if options and "episode" in options:
            episode = options["episode"]
            if not isinstance(episode, Episode):
                raise InputTypeError(
                    f"reset option 'episode' must be an Episode (sb3_davnav.datasets.episodes), got {episode!r}"
                )
            return episode
        if self._episodes is not None:
            ep = self._episodes[self._episode_cursor % len(self._episodes)]
            self._episode_cursor += 1
            return ep
        index = int(self._rng.integers(self._num_scenes))
        dynamic = self.dynamic and self._rng.random() < self.dynamic_fraction
        return sample_episode(
            self._rng,
            self.scene_source.scene(self.split, index),
            index,
            self.sound_names,
            dynamic=dynamic,
            complex_scenarios=self.scenario_config,
            split=self.split,
            min_hops=self.start_hops[0],
            max_hops=self.start_hops[1],
        )

    def set_start_hops(self, start_hops: Sequence[int | None] | None) -> None:
        """Change the geodesic range of the episodes sampled from the next reset on (a
        curriculum callback calls it through ``VecEnv.env_method``)."""
        self.start_hops = arguments.check_start_hops(start_hops)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        release_freed_memory()  # what evicted cache entries freed, back to the system (rate-limited)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            self._episode_cursor = 0
        ep = self._next_episode(options)
        self.episode = ep
        self._scene = self.scene_source.scene(ep.split, ep.scene_index)
        # Every draw within the episode comes from its own seed: episodes replay exactly.
        self._ep_rng = np.random.default_rng(ep.seed)
        self.agent_node = int(ep.start_node)
        self.agent_heading = int(ep.start_heading) % 360
        self.source = MovingSource(
            self._scene,
            ep.source_node,
            self.agent_node,
            self.move_probability,
            self._ep_rng,
            static=not ep.dynamic,
        )
        self.scenario = ep.scenario if ep.scenario is not None else EpisodeScenario()
        self._target_key, self._target_clip = self._clip_for(self.scenario.second_sound)
        if self.augmentation is not None:
            self.episode_audio = self.augmentation.draw(ep.seed, self.sample_rate, len(self._target_clip))
        self._distractor_audible = False
        self._draw_step_audio()
        self.num_steps = 0
        self.collision = False
        self.agent_trajectory = [self.agent_node]
        self.recorder = self._recorder(self._scene, ep)
        self.recorder.reset(self.agent_node, self.agent_heading, self.source.node)
        self._done = False
        for hook in self.step_hooks:
            hook(self)
        return self.observation(), self._info()

    @staticmethod
    def _recorder(scene: Scene, episode: Episode | None = None) -> EpisodeRecorder:
        """An episode recorder whose n* counts are computed once per (start, goal); the
        episode's own n* (``episode.optimal_actions``, a dataset's ``num_action``) is SNA's
        from its start pose to its source."""
        table, neighbors = scene.hops, scene.neighbors
        memo: dict[tuple[int, float, int], int] = {}
        if episode is not None and episode.optimal_actions is not None:
            pose = (int(episode.start_node), float(int(episode.start_heading) % 360), int(episode.source_node))
            memo[pose] = int(episode.optimal_actions)

        def count_once(start: int, heading: float, goal: int) -> int:
            key = (start, heading, goal)
            if key not in memo:
                memo[key] = count_optimal_actions(neighbors, start, heading, goal)
            return memo[key]

        return EpisodeRecorder(
            hops=lambda a, b: int(table[a, b]),
            positions=scene.positions,
            grid_size=scene.grid_size,
            count_optimal_actions=count_once,
        )

    def _clip_for(self, second: str | None) -> tuple[str, np.ndarray]:
        """The target's sound key and clip; a second sound at the target is mixed in."""
        ep = self.episode
        assert ep is not None
        self.pitch = 1.0
        if self.pitch_range is not None:
            low, high = np.log(self.pitch_range)
            draw = np.random.default_rng([ep.seed, _PITCH_STREAM]).uniform(low, high)
            self.pitch = round(float(np.exp(draw)), 2)
        if self.pitch == 1.0:
            key, clip = ep.sound, self.bank.get(ep.sound, self.sample_rate)
        else:
            key, clip = f"{ep.sound}@x{self.pitch:.2f}", self.bank.pitched(ep.sound, self.sample_rate, self.pitch)
        if second is None:
            return key, clip
        return f"{key}+{second}", clip + self.bank.get(second, self.sample_rate)

    def _draw_step_audio(self) -> None:
        """Per-step draws of the complex scenarios: distractor audibility, SpecAugment."""
        cfg = self.scenario_config
        if cfg is None or self.episode is None or self.episode.scenario is None:
            self._distractor_audible = False
            self._spec_rng_state = None
            return
        self._distractor_audible = (
            self.scenario.distractor_node is not None
            and self._ep_rng.random() < cfg.distractor_audible_probability
        )
        # SpecAugment draws its own stream so that skipping an observation (waypoint
        # wrappers observe once per decision) never shifts the motion draws.
        self._spec_seed = int(self._ep_rng.integers(2**31 - 1))

    # ------------------------------------------------------------------ dynamics
    def primitive_step(self, action: int) -> tuple[float, bool, bool, dict]:
        """Apply one raw action without computing an observation.

        Returns ``(reward, terminated, truncated, info)``. Wrappers that take several
        primitive steps per decision call this and :meth:`observation` once at the end.
        """
        self.check_can_step()
        action = check_action(action, 4, ACTION_NAMES)
        scene = self.scene
        agent_before, source_then = self.agent_node, self.source.node
        self.collision = False
        if action == MOVE_FORWARD:
            nb = scene.forward_neighbor(self.agent_node, self.agent_heading)
            if nb is None:
                self.collision = True
            else:
                self.agent_node = nb
        elif action == TURN_LEFT:
            self.agent_heading = (self.agent_heading + 90) % 360
        elif action == TURN_RIGHT:
            self.agent_heading = (self.agent_heading - 90) % 360
        self.num_steps += 1
        self.agent_trajectory.append(self.agent_node)
        success = False
        if action == STOP:
            success = self.agent_node == self.source.node
        else:
            self.source.step(self.agent_node)
        self.recorder.step(action, self.agent_node, self.agent_heading, self.source.node)
        reward = self._step_reward(agent_before, self.agent_node, source_then)
        if action == STOP:
            reward += stop_reward(success, success_reward=self.success_reward, wrong_stop_reward=self.wrong_stop_reward)
        terminated = action == STOP
        truncated = not terminated and self.num_steps >= self.max_episode_steps
        return reward, terminated, truncated, self._end_step(terminated, truncated)

    def idle_step(self) -> tuple[float, bool, bool, dict]:
        """Let one step of time pass with the agent standing still (the continuous-action
        wrapper's *idle*): the source may move, the slack reward applies, the step counts
        toward ``max_episode_steps``; it is no agent action, so the metrics' action counts
        and path length do not change."""
        self.check_can_step()
        self.collision = False
        self.num_steps += 1
        source_then = self.source.node
        self.source.step(self.agent_node)
        # The agent stands still: its progress term is zero by the same rule as a move's.
        reward = self._step_reward(self.agent_node, self.agent_node, source_then)
        truncated = self.num_steps >= self.max_episode_steps
        return reward, False, truncated, self._end_step(False, truncated)

    def check_can_step(self) -> None:
        """Raise gymnasium's ``ResetNeeded`` before the first ``reset()`` and after an
        episode's end (the wrappers call it before they act)."""
        if self._done is None:
            raise ResetNeeded("call reset() before step(): the env has no episode yet")
        if self._done:
            raise ResetNeeded("the episode has ended: call reset()")

    def _step_reward(self, agent_before: int, agent_after: int, source_node: int) -> float:
        """Slack plus the progress of the agent's own move: geodesics from its node before
        and after the move to ``source_node``, where the source stood when the agent moved."""
        return progress_reward(
            self.scene.hops, self.scene.grid_size, agent_before, agent_after, source_node,
            slack=self.slack_reward, scale=self.reward_scale,
        )

    def _end_step(self, terminated: bool, truncated: bool) -> dict:
        """What closes every step: the next step's audio draws, the hooks, the info."""
        self._done = terminated or truncated
        if not self._done:
            self._draw_step_audio()
        for hook in self.step_hooks:
            hook(self)
        info = self._info()
        info.update(self.episode_metrics())
        return info

    def full_observation(self) -> dict[str, np.ndarray]:
        """The observation with every wrapper's additions; the bare env's is its own."""
        return self.observation()

    def step(self, action: int):
        reward, terminated, truncated, info = self.primitive_step(action)
        return self.observation(), reward, terminated, truncated, info

    def episode_metrics(self) -> dict[str, float]:
        """success, spl, sna, dspl, dsna, num_actions, path_length, geodesic_start, is_success."""
        m = self.recorder.summary()
        out = {
            k: m[k]
            for k in ("success", "spl", "sna", "dspl", "dsna", "num_actions", "path_length", "geodesic_start")
        }
        out["num_actions"] = int(out["num_actions"])
        out["is_success"] = bool(m["success"])
        out["dynamic"] = bool(self.episode.dynamic) if self.episode else False
        return out

    def _info(self) -> dict:
        return {
            "agent_node": int(self.agent_node),
            "agent_heading": int(self.agent_heading),
            "source_node": int(self.source.node),
            "collision": bool(self.collision),
        }

    # ------------------------------------------------------------------ observations
    def current_audio(self) -> np.ndarray:
        """What the agent hears now: float32 (2, n), target (+ second sound) + distractor."""
        scene = self.scene
        audio = scene.hear_audio(
            self._target_key, self._target_clip, self.source.node, self.agent_node, self.agent_heading
        )
        if self._distractor_audible:
            d_sound = self.scenario.distractor_sound
            assert d_sound is not None and self.scenario.distractor_node is not None
            audio = audio + scene.hear_audio(
                d_sound,
                self.bank.get(d_sound, self.sample_rate),
                self.scenario.distractor_node,
                self.agent_node,
                self.agent_heading,
            )
        return audio

    def spectrogram(self) -> np.ndarray:
        """The ``spectrogram`` observation of the current state."""
        scene = self.scene
        augmented = self.episode_audio
        if self._distractor_audible or (augmented is not None and augmented.noise is not None):
            from sb3_davnav.world.spectrogram import binaural_spectrogram

            audio = self.current_audio()
            spec = binaural_spectrogram(audio if augmented is None else augmented.add_noise(audio))
        else:
            spec = scene.hear(
                self._target_key, self._target_clip, self.source.node, self.agent_node, self.agent_heading
            )
        if augmented is not None:  # level and tilt, both ears alike
            spec = augmented.apply_to_spectrogram(spec)
        if self.scenario_config is not None and self.episode is not None and self.episode.scenario is not None:
            cfg = self.scenario_config
            spec, _ = spec_augment(
                spec,
                np.random.default_rng(self._spec_seed),
                cfg.frequency_mask,
                cfg.time_mask_for(self.sample_rate),
            )
        return np.minimum(spec, arguments.SPECTROGRAM_HIGH, dtype=np.float32)

    def observation(self) -> dict[str, np.ndarray]:
        """The observation of the current state (depth and spectrogram)."""
        return {
            "depth": self.scene.depth(self.agent_node, self.agent_heading),
            "spectrogram": self.spectrogram(),
        }

    # ------------------------------------------------------------------ helpers
    def oracle_action(self) -> int:
        """The shortest-path oracle's next raw action (:func:`~.oracle.raw_oracle_action`)."""
        return raw_oracle_action(self)

    def render(self):
        """The top-down view (uint8 RGB): the plan, the shortest path from the start
        (green), the source's path (red) and the agent's (blue). Every frame of an env has
        one size, that of the scene source's largest plan (smaller plans are centred on it),
        as video recorders (SB3's VecVideoRecorder, Gymnasium's RecordVideo) need, with
        sides rounded up to multiples of 16 pixels so that their H.264 videos are yuv420p,
        which browsers and QuickTime play."""
        if self.render_mode != "rgb_array":
            return None
        from sb3_davnav.world.topdown import pad_image, render_topdown, topdown_shape, video_shape

        if self._frame_shape is None:
            self._frame_shape = video_shape(topdown_shape(*self.scene_source.largest_plan()))

        scene = self.scene
        pos = scene.positions
        optimal = scene.shortest_path(self.agent_trajectory[0], self.source.trajectory[0])
        paths = [
            (pos[optimal], (40, 170, 60)),
            (pos[self.source.trajectory], (220, 40, 40)),
            (pos[self.agent_trajectory], (40, 80, 230)),
        ]
        ax, ay = pos[self.agent_node]
        sx, sy = pos[self.source.node]
        markers = [(float(sx), float(sy), (220, 40, 40), 6), (float(ax), float(ay), (40, 80, 230), 6)]
        return pad_image(render_topdown(scene.plan, paths=paths, markers=markers), self._frame_shape)

    def close(self) -> None:
        self._scene = None


def bare_env(env: gym.Env) -> AudioGoalEnv:
    """The :class:`AudioGoalEnv` inside ``env`` (its ``unwrapped``); a ValueError for any
    other env, as the wrappers and planners need this one."""
    base = env.unwrapped
    if not isinstance(base, AudioGoalEnv):
        raise ValueError(f"these wrappers need an AudioGoalEnv inside, got {type(base).__name__}")
    return base
