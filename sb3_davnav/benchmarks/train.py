"""Training-speed benchmark of the AV-Nav, AV-WaN and DAV-Nav policies with DAVNavPPO.

Speed is environment steps per second *including* the PPO updates (``learn`` wall time),
after one warm-up update, as the median of a few repeats. By default the env is the real
``DynamicAudioGoal-v0`` on ``replica_like`` in each model's thesis form (AV-Nav raw actions;
AV-WaN 9x9 waypoints with both maps; DAV-Nav 3x3 waypoints with the geometric map);
``--env synthetic`` uses ``SyntheticNavEnv`` instead (random observations with the same
spaces), so that the figure is the learner's cost alone.

    python -m sb3_davnav.benchmarks.train --policies davnav --profiles small full
    python -m sb3_davnav.benchmarks.train --padding --profiles full --n-envs 2 --batch-size 150
        # padding-aware vs padded DAV-Nav (the padded full model needs minibatches to fit in RAM)
    sb3-davnav bench train [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from sb3_davnav.algorithms.ppo import DAVNavPPO
from sb3_davnav.common.validation import check_choice
from sb3_davnav.policies.extractors import PROFILES
from sb3_davnav.policies.recurrent import AVNavPolicy, AVWaNPolicy, DAVNavPolicy, GRUPolicy

POLICIES: dict[str, type[GRUPolicy]] = {"avnav": AVNavPolicy, "avwan": AVWaNPolicy, "davnav": DAVNavPolicy}
ACTION_MAP_SIZES: dict[str, int | None] = {"avnav": None, "avwan": 9, "davnav": 3}
REPLICA_SPECTROGRAM_SHAPE = (65, 69, 2)  # 44.1 kHz
FULL_MAP_SIZE = 200  # cells of 0.1 m
SMALL_MAP_SIZE = 64  # the small profile's crop
ACOUSTIC_MAP_SIZE = 20

EnvFactory = Callable[[str, str], gym.Env]


class SyntheticNavEnv(gym.Env):
    """Random observations with the spaces of the navigation envs, for measuring and
    testing learners without the simulator.

    Observations (float32, channels last): "depth" (D, D, 1) in [0, 1], "spectrogram"
    (F, T, 2) in [0, 10], and per ``policy``: AV-Nav nothing more, raw actions
    Discrete(4); AV-WaN "geometric_map" (M, M, 2), "acoustic_map" (A, A, 1) and
    "action_mask" over 9x9 waypoints; DAV-Nav "geometric_map" and "action_mask" over 3x3.
    The mask keeps the centre (STOP) valid and drops each other waypoint with probability
    ``invalid_fraction``. Episodes last a uniform number of steps in ``episode_length``
    and end truncated with probability ``truncate_probability``, else terminated.
    Rewards are standard normal. ``invalid_actions`` counts actions taken that the last
    mask forbade. ``action_mask=False`` drops the mask (the waypoints stay).
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        policy: str = "davnav",
        spectrogram_shape: tuple[int, int, int] = REPLICA_SPECTROGRAM_SHAPE,
        map_size: int = FULL_MAP_SIZE,
        acoustic_map_size: int = ACOUSTIC_MAP_SIZE,
        depth_size: int = 128,
        episode_length: tuple[int, int] = (5, 60),
        invalid_fraction: float = 0.3,
        truncate_probability: float = 0.5,
        action_mask: bool = True,
    ) -> None:
        check_choice("policy", policy, POLICIES)
        if not 1 <= episode_length[0] <= episode_length[1]:
            raise ValueError(f"episode_length={episode_length} must be (min, max) with 1 <= min <= max")
        if not 0.0 <= invalid_fraction < 1.0:
            raise ValueError(f"invalid_fraction={invalid_fraction} must be in [0, 1)")
        self.policy = policy
        self.episode_length = episode_length
        self.invalid_fraction = invalid_fraction
        self.truncate_probability = truncate_probability
        boxes: dict[str, spaces.Box] = {
            "depth": spaces.Box(0.0, 1.0, (depth_size, depth_size, 1), np.float32),
            "spectrogram": spaces.Box(0.0, 10.0, spectrogram_shape, np.float32),
        }
        if policy in ("avwan", "davnav"):
            boxes["geometric_map"] = spaces.Box(0.0, 1.0, (map_size, map_size, 2), np.float32)
        if policy == "avwan":
            boxes["acoustic_map"] = spaces.Box(0.0, 1.0, (acoustic_map_size, acoustic_map_size, 1), np.float32)
        side = ACTION_MAP_SIZES[policy]
        self.n_actions = 4 if side is None else side * side
        if side is not None and action_mask:
            boxes["action_mask"] = spaces.Box(0.0, 1.0, (self.n_actions,), np.float32)
        self.observation_space = spaces.Dict(boxes)
        self.action_space = spaces.Discrete(self.n_actions)
        self.invalid_actions = 0
        self.actions_taken = 0
        self._length = 0
        self._t = 0
        self._mask: np.ndarray | None = None

    def _observation(self) -> dict[str, np.ndarray]:
        obs = {}
        for key, box in self.observation_space.spaces.items():
            if key == "action_mask":
                mask = (self.np_random.random(self.n_actions) >= self.invalid_fraction).astype(np.float32)
                mask[self.n_actions // 2] = 1.0  # STOP is always possible
                self._mask = mask
                obs[key] = mask
            else:
                obs[key] = self.np_random.random(box.shape, dtype=np.float32) * box.high.flat[0]
        return obs

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict]:
        super().reset(seed=seed)
        self._t = 0
        self._length = int(self.np_random.integers(self.episode_length[0], self.episode_length[1] + 1))
        return self._observation(), {}

    def step(self, action: int) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        action = int(action)
        if not 0 <= action < self.n_actions:
            raise ValueError(f"action={action} is outside Discrete({self.n_actions})")
        self.actions_taken += 1
        if self._mask is not None and self._mask[action] < 0.5:
            self.invalid_actions += 1
        self._t += 1
        done = self._t >= self._length
        truncated = done and bool(self.np_random.random() < self.truncate_probability)
        reward = float(self.np_random.standard_normal())
        return self._observation(), reward, done and not truncated, truncated, {}


def real_env_factory(policy: str, profile: str) -> gym.Env:
    """The real dynamic task in the model's thesis form; the small profile sees a 64x64 crop."""
    import sb3_davnav  # noqa: F401  (registers the ids)

    map_size = FULL_MAP_SIZE if profile == "full" else SMALL_MAP_SIZE
    forms: dict[str, dict[str, Any]] = {
        "avnav": {"action_space": "raw"},
        "avwan": {"action_space": "waypoints", "waypoint_grid": 9, "maps": ["geometric", "acoustic"]},
        "davnav": {"action_space": "waypoints", "waypoint_grid": 3, "maps": ["geometric"]},
    }
    return gym.make("DynamicAudioGoal-v0", scenes="replica_like", map_size=map_size, **forms[policy])


def synthetic_env_factory(policy: str, profile: str) -> gym.Env:
    """The default env of the benchmark: ``SyntheticNavEnv`` with the 44.1 kHz spectrogram
    and a 200x200 map (full profile) or a 64x64 crop (small profile)."""
    return SyntheticNavEnv(policy=policy, map_size=FULL_MAP_SIZE if profile == "full" else SMALL_MAP_SIZE)


class _PhaseTimer(BaseCallback):
    """Wall time spent collecting rollouts, and how padded each rollout's sequences are."""

    def __init__(self) -> None:
        super().__init__()
        self.rollout_s = 0.0
        self.padding_factors: list[float] = []
        self._start = 0.0

    def _on_rollout_start(self) -> None:
        self._start = time.perf_counter()

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self.rollout_s += time.perf_counter() - self._start
        self.padding_factors.append(padding_factor(self.model.rollout_buffer.episode_starts))


def padding_factor(episode_starts: np.ndarray) -> float:
    """Rows of the padded batch per real row, for a (n_steps, n_envs) array of episode
    starts cut into sequences as sb3-contrib does (one minibatch, ignoring its random split)."""
    n_steps, n_envs = episode_starts.shape
    lengths = []
    for env in range(n_envs):
        cuts = [0, *[t for t in range(1, n_steps) if episode_starts[t, env] > 0.5], n_steps]
        lengths += [b - a for a, b in zip(cuts[:-1], cuts[1:])]
    return len(lengths) * max(lengths) / (n_steps * n_envs)


def measure(
    policy: str,
    profile: str,
    env_factory: EnvFactory | None = None,
    n_envs: int = 4,
    n_steps: int = 150,
    n_epochs: int = 4,
    total_updates: int = 2,
    repeats: int = 3,
    padding_aware: bool = True,
    batch_size: int | None = None,
    seed: int = 0,
    warmup_updates: int = 1,
    subprocess_envs: bool = False,
) -> dict[str, Any]:
    """Training speed of one policy/profile: env steps per second including updates
    (median of ``repeats`` runs of ``total_updates`` updates each, after ``warmup_updates``).
    ``subprocess_envs`` steps the envs in worker processes (SubprocVecEnv), as training
    with real envs does."""
    check_choice("policy", policy, POLICIES)
    check_choice("profile", profile, PROFILES)
    if total_updates < 1 or repeats < 1:
        raise ValueError(f"total_updates={total_updates} and repeats={repeats} must both be >= 1")
    factory = env_factory or synthetic_env_factory
    vec_env_cls = SubprocVecEnv if subprocess_envs else DummyVecEnv
    env = vec_env_cls([partial(factory, policy, profile) for _ in range(n_envs)])
    model = DAVNavPPO(
        POLICIES[policy],
        env,
        n_steps=n_steps,
        n_epochs=n_epochs,
        batch_size=batch_size,
        padding_aware=padding_aware,
        policy_kwargs={"profile": profile},
        seed=seed,
        device="cpu",
    )
    steps = n_steps * n_envs
    if warmup_updates:
        model.learn(warmup_updates * steps)  # first allocations and lazy initialisation
    speeds, rollout_s, train_s, factors, cpu = [], [], [], [], []
    for _ in range(repeats):
        timer = _PhaseTimer()
        start, start_cpu = time.perf_counter(), time.process_time()
        model.learn(total_updates * steps, callback=timer, reset_num_timesteps=False)
        wall = time.perf_counter() - start
        cpu.append((time.process_time() - start_cpu) / wall)
        speeds.append(total_updates * steps / wall)
        rollout_s.append(timer.rollout_s / total_updates)
        train_s.append((wall - timer.rollout_s) / total_updates)
        factors += timer.padding_factors
    env.close()
    return {
        "policy": policy,
        "profile": profile,
        "padding_aware": padding_aware,
        "n_envs": n_envs,
        "n_steps": n_steps,
        "n_epochs": n_epochs,
        "batch_size": batch_size,
        "updates": total_updates,
        "repeats": repeats,
        "parameters": sum(p.numel() for p in model.policy.parameters()),
        "steps_per_s": float(np.median(speeds)),
        "steps_per_s_runs": [round(s, 2) for s in speeds],
        "rollout_s_per_update": float(np.median(rollout_s)),
        "train_s_per_update": float(np.median(train_s)),
        "padding_factor": float(np.mean(factors)),
        "torch_threads": th.get_num_threads(),
        # CPU seconds per wall second: below the thread count when other processes compete
        "cpu_fraction": float(np.median(cpu)),
    }


def run(
    policies: Sequence[str] = ("avnav", "avwan", "davnav"),
    profiles: Sequence[str] = ("small", "full"),
    n_envs: int = 4,
    n_steps: int = 150,
    n_epochs: int = 4,
    total_updates: int = 2,
    env_factory: EnvFactory | None = None,
    repeats: int = 3,
    padding_aware: bool = True,
    batch_size: int | None = None,
    torch_threads: int = 1,
    warmup_updates: int = 1,
    subprocess_envs: bool = False,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """``measure`` for every policy and profile; ``env_factory(policy, profile)`` makes one
    env (default ``synthetic_env_factory``). Torch runs ``torch_threads`` threads meanwhile.
    With ``progress``, a line before and after each measurement (each takes tens of
    seconds to minutes, and the table comes at the end)."""
    threads = th.get_num_threads()
    th.set_num_threads(torch_threads)
    pairs = [(policy, profile) for policy in policies for profile in profiles]
    records = []
    try:
        for i, (policy, profile) in enumerate(pairs, 1):
            if progress:
                print(f"bench train {i}/{len(pairs)}: {policy} {profile}, {repeats} repeat(s) of "
                      f"{warmup_updates} + {total_updates} updates ...", flush=True)
            started = time.perf_counter()
            records.append(measure(
                policy, profile, env_factory, n_envs, n_steps, n_epochs, total_updates, repeats, padding_aware,
                batch_size, warmup_updates=warmup_updates, subprocess_envs=subprocess_envs,
            ))
            if progress:
                print(f"bench train {i}/{len(pairs)}: {policy} {profile} done in "
                      f"{time.perf_counter() - started:.0f} s", flush=True)
        return records
    finally:
        th.set_num_threads(threads)


def compare_padding(
    policy: str = "davnav",
    profile: str = "full",
    n_envs: int = 4,
    n_steps: int = 150,
    n_epochs: int = 4,
    total_updates: int = 1,
    env_factory: EnvFactory | None = None,
    repeats: int = 3,
    batch_size: int | None = None,
    torch_threads: int = 1,
    warmup_updates: int = 1,
    subprocess_envs: bool = False,
) -> dict[str, Any]:
    """Padding-aware vs padded training of one policy: both records and the speed-ups of
    the whole loop (steps/s) and of the update phase alone."""
    common = dict(
        env_factory=env_factory, n_envs=n_envs, n_steps=n_steps, n_epochs=n_epochs,
        total_updates=total_updates, repeats=repeats, batch_size=batch_size, torch_threads=torch_threads,
        warmup_updates=warmup_updates, subprocess_envs=subprocess_envs,
    )
    aware = run([policy], [profile], padding_aware=True, **common)[0]  # type: ignore[arg-type]
    padded = run([policy], [profile], padding_aware=False, **common)[0]  # type: ignore[arg-type]
    return {
        "aware": aware,
        "padded": padded,
        "speedup": aware["steps_per_s"] / padded["steps_per_s"],
        "train_speedup": padded["train_s_per_update"] / aware["train_s_per_update"],
    }


def format_table(records: Sequence[dict[str, Any]]) -> str:
    """The records as a plain-text table."""
    header = (
        f"{'policy':<8}{'profile':<8}{'padding':<9}{'params':>11}{'steps/s':>10}{'rollout s':>11}{'train s':>10}"
        f"{'pad x':>7}{'cpu':>6}"
    )
    lines = [header, "-" * len(header)]
    for r in records:
        lines.append(
            f"{r['policy']:<8}{r['profile']:<8}{'aware' if r['padding_aware'] else 'padded':<9}"
            f"{r['parameters']:>11,}{r['steps_per_s']:>10.1f}{r['rollout_s_per_update']:>11.2f}"
            f"{r['train_s_per_update']:>10.2f}{r['padding_factor']:>7.2f}{r['cpu_fraction']:>6.2f}"
        )
    return "\n".join(lines)


def main(quick: bool = False, argv: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """Print the training-speed table (``sb3-davnav bench train``); ``quick`` for a smoke
    run of the small profiles. ``argv`` are command-line options (see ``--help``); the
    full profiles take minutes per policy on a 2-core CPU, so they get ``--full-repeats``."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policies", nargs="+", default=list(POLICIES), choices=list(POLICIES))
    profiles = ["small"] if quick else ["small", "full"]
    parser.add_argument("--profiles", nargs="+", default=profiles, choices=list(PROFILES))
    parser.add_argument("--n-envs", type=int, default=4)
    parser.add_argument("--n-steps", type=int, default=150)
    parser.add_argument("--n-epochs", type=int, default=4)
    parser.add_argument("--batch-size", type=int, default=None, help="minibatch size; default one minibatch")
    parser.add_argument("--updates", type=int, default=1 if quick else 2, help="timed updates per repeat")
    parser.add_argument("--repeats", type=int, default=1 if quick else 3)
    parser.add_argument("--full-repeats", type=int, default=1, help="repeats of the full profiles")
    parser.add_argument("--warmup", type=int, default=1, help="untimed updates before timing")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--padded", action="store_true", help="measure sb3-contrib's padded training")
    parser.add_argument("--padding", action="store_true", help="compare padding-aware and padded DAV-Nav per profile")
    parser.add_argument("--env", choices=["real", "synthetic"], default="real",
                        help="the real DynamicAudioGoal-v0 (default) or random observations")
    args = parser.parse_args([] if argv is None else list(argv))
    factory = real_env_factory if args.env == "real" else synthetic_env_factory
    common = dict(
        env_factory=factory,
        subprocess_envs=args.env == "real",
        n_envs=args.n_envs, n_steps=args.n_steps, n_epochs=args.n_epochs, total_updates=args.updates,
        batch_size=args.batch_size, torch_threads=args.threads, warmup_updates=args.warmup,
    )
    records: list[dict[str, Any]] = []
    if args.padding:
        for profile in args.profiles:
            repeats = args.full_repeats if profile == "full" else args.repeats
            result = compare_padding("davnav", profile, repeats=repeats, **common)  # type: ignore[arg-type]
            print(format_table([result["aware"], result["padded"]]))
            print(
                f"padding-aware speed-up: {result['speedup']:.2f}x overall, "
                f"{result['train_speedup']:.2f}x in updates"
            )
            records += [result["aware"], result["padded"]]
        return records
    for profile in args.profiles:
        repeats = args.full_repeats if profile == "full" else args.repeats
        records += run(  # type: ignore[arg-type]
            args.policies, [profile], repeats=repeats, padding_aware=not args.padded, progress=True, **common
        )
    print(f"training env steps per second incl. updates ({args.env} env, {args.threads} torch thread(s), "
          f"median of repeats; cpu = CPU s per wall s)")
    print(format_table(records))
    return records


if __name__ == "__main__":
    main(argv=sys.argv[1:])
