"""Env speed: steps per second on one core (``sb3-davnav bench env``).

Each configuration runs a random policy for a warm-up and then for timed repeats; the
figure is the median over repeats. Caches (depth images, spectrograms) warm up as in a
real training run, where agents revisit nodes, so the figures are steady-state ones.
"""

from __future__ import annotations

import os
import time
from statistics import median
from typing import Any

import numpy as np

__all__ = ["CONFIGS", "TARGETS", "main", "run"]

# name -> (env id, kwargs)
CONFIGS: dict[str, tuple[str, dict[str, Any]]] = {
    "raw static clean": ("AudioGoal-v0", {}),
    "raw dynamic clean": ("DynamicAudioGoal-v0", {"dynamic_fraction": 1.0}),
    "raw dynamic complex": ("DynamicAudioGoal-v0", {"dynamic_fraction": 1.0, "complex_scenarios": True}),
    "waypoints 3x3 + geometric map (static)": (
        "AudioGoal-v0",
        {"action_space": "waypoints", "maps": ["geometric"]},
    ),
    "waypoints 3x3 + geometric map (dynamic)": (
        "DynamicAudioGoal-v0",
        {"action_space": "waypoints", "maps": ["geometric"], "dynamic_fraction": 1.0},
    ),
}
TARGETS = {
    "raw static clean": 2000,
    "raw dynamic clean": 1000,
    "raw dynamic complex": 300,
    "waypoints 3x3 + geometric map (static)": 300,
}


def _steps_per_second(env: Any, steps: int, rng: np.random.Generator) -> float:
    """Random agent that never calls STOP, so that episodes are long, as a learning
    agent's are (a uniform random agent would stop after four steps on average)."""
    masked = "action_mask" in env.observation_space.spaces
    stop = env.action_space.n // 2 if masked else 0
    obs, _ = env.reset(seed=int(rng.integers(1 << 30)))
    start = time.perf_counter()
    for _ in range(steps):
        if masked:
            allowed = np.flatnonzero(obs["action_mask"])
            allowed = allowed[allowed != stop]
            action = int(rng.choice(allowed)) if len(allowed) else stop
        else:
            action = int(rng.integers(1, 4))
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            obs, _ = env.reset(seed=int(rng.integers(1 << 30)))
    return steps / (time.perf_counter() - start)


def run(
    family: str = "replica_like",
    steps: int = 2000,
    repeats: int = 5,
    warmup: int = 4000,
    seed: int = 0,
    configs: dict[str, tuple[str, dict[str, Any]]] | None = None,
) -> list[dict[str, Any]]:
    """Median steps/s of each configuration; waypoint forms count decisions."""
    import gymnasium as gym
    import torch

    from sb3_davnav.envs import register_envs
    from sb3_davnav.world.scene import spectrogram_cache_stats

    register_envs()

    torch.set_num_threads(1)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    rows = []
    for name, (env_id, kwargs) in (configs or CONFIGS).items():
        env = gym.make(env_id, scenes=family, max_episode_steps=200, **kwargs)
        rng = np.random.default_rng(seed)
        _steps_per_second(env, warmup, rng)
        before = spectrogram_cache_stats()
        figures = [_steps_per_second(env, steps, rng) for _ in range(repeats)]
        hits, misses = (now - then for now, then in zip(spectrogram_cache_stats(), before))
        rows.append(
            {
                "config": name,
                "family": family,
                "steps_per_s": median(figures),
                "min": min(figures),
                "max": max(figures),
                "target": TARGETS.get(name),
                # share of the timed spectrogram lookups that had to compute one (mixtures
                # with an audible distractor are computed without a lookup)
                "spectrogram_misses": misses / max(1, hits + misses),
            }
        )
        env.close()
    return rows


def main(quick: bool = False) -> list[dict[str, Any]]:
    """Print the figures for both families (the targets are replica_like's)."""
    steps, repeats, warmup = (300, 2, 300) if quick else (2000, 5, 4000)
    rows = []
    for family in ("replica_like", "mp3d_like"):
        family_rows = run(family=family, steps=steps, repeats=repeats, warmup=warmup)
        rows += family_rows
        print(f"env steps per second, one core, {family} (median of {repeats} x {steps}; waypoint forms: decisions/s)")
        for r in family_rows:
            target = f"(target >= {r['target']})" if r["target"] and family == "replica_like" else ""
            print(
                f"  {r['config']:42s} {r['steps_per_s']:8.0f}  [{r['min']:.0f}..{r['max']:.0f}]"
                f"  uncached spectrograms {100 * r['spectrogram_misses']:3.0f} %  {target}"
            )
    return rows


if __name__ == "__main__":  # pragma: no cover
    main()
