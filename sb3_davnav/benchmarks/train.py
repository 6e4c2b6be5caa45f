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
import itertools
import sys
import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from sb3_davnav.algorithms.ppo import DAVNavPPO
from sb3_davnav.common.synthetic import SyntheticNavEnv
from sb3_davnav.common.validation import check_choice
from sb3_davnav.policies.extractors import PROFILES
from sb3_davnav.policies.recurrent import AVNavPolicy, AVWaNPolicy, DAVNavPolicy, GRUPolicy

POLICIES: dict[str, type[GRUPolicy]] = {"avnav": AVNavPolicy, "avwan": AVWaNPolicy, "davnav": DAVNavPolicy}

EnvFactory = Callable[[str, str], gym.Env]


def real_env_factory(policy: str, profile: str) -> gym.Env:
    """The real dynamic task in the model's thesis form (its registered id: the model's
    action space and maps, the profile's map crop)."""
    from sb3_davnav.envs import model_env_id, register_envs

    register_envs()
    return gym.make(model_env_id(policy, "dynamic", profile), scenes="replica_like")


def synthetic_env_factory(policy: str, profile: str) -> gym.Env:
    """The default env of the benchmark: ``SyntheticNavEnv`` with the 44.1 kHz spectrogram
    and the profile's map crop (200x200 full, 64x64 small)."""
    from sb3_davnav.envs import PROFILE_MAP_SIZE

    return SyntheticNavEnv(policy=policy, map_size=PROFILE_MAP_SIZE[profile])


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
        buffer = self.model.rollout_buffer  # type: ignore[attr-defined]  # an on-policy algorithm's
        self.padding_factors.append(padding_factor(buffer.episode_starts))


def padding_factor(episode_starts: np.ndarray) -> float:
    """Rows of the padded batch per real row, for a (n_steps, n_envs) array of episode
    starts cut into sequences as sb3-contrib does (one minibatch, ignoring its random split)."""
    n_steps, n_envs = episode_starts.shape
    lengths = []
    for env in range(n_envs):
        cuts = [0, *[t for t in range(1, n_steps) if episode_starts[t, env] > 0.5], n_steps]
        lengths += [b - a for a, b in itertools.pairwise(cuts)]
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
            result = compare_padding("davnav", profile, repeats=repeats, **common)
            print(format_table([result["aware"], result["padded"]]))
            print(
                f"padding-aware speed-up: {result['speedup']:.2f}x overall, "
                f"{result['train_speedup']:.2f}x in updates"
            )
            records += [result["aware"], result["padded"]]
        return records
    for profile in args.profiles:
        repeats = args.full_repeats if profile == "full" else args.repeats
        records += run(
            args.policies, [profile], repeats=repeats, padding_aware=not args.padded, progress=True, **common
        )
    print(f"training env steps per second incl. updates ({args.env} env, {args.threads} torch thread(s), "
          f"median of repeats; cpu = CPU s per wall s)")
    print(format_table(records))
    return records


if __name__ == "__main__":
    main(argv=sys.argv[1:])
