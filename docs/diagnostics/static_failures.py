"""Why static AudioGoal episodes fail: diagnostics of a learning-benchmark run.

Reads a run of ``sb3-davnav bench learning`` (its ``run.json``, ``final.zip`` and
``evaluation/episodes.json``) and prints one of three things:

``trace RUN SOUNDS IDS``
    replays test episodes (comma-separated ids) with the run's model; per episode, how many
    decisions the agent spent on the source's node and within one hop of it (an agent that
    stands on the node and never chooses STOP circles it).
``cross RUN ENV_ID EPISODES``
    the run's model on another task's test episodes (``AudioGoal-v0``,
    ``DynamicAudioGoal-v0``): SR per sound split, and how many failures reach the limit.
``peak RUN``
    the loudness peak at the source of each of the run's test episodes (summed spectrogram
    on the source's node over that of its loudest neighbour node, best heading of each),
    median per outcome: success, wrong STOP, 500-step limit.

Run from the repository root with the package installed, for example::

    python docs/diagnostics/static_failures.py --log-root runs/learning trace davnav-static heard 93,70

The figures it gave are in docs/learning.md and docs/probes.jsonl ("static-failures").
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from sb3_davnav.evaluation.evaluate import AgentSpec, evaluate, fixed_episodes, make_agent
from sb3_davnav.envs.kinds import Condition, EnvConfig


def _run(root: Path, run: str, seed: int) -> tuple[Path, EnvConfig]:
    folder = root / f"{run}-seed{seed}"
    meta = json.loads((folder / "run.json").read_text())
    return folder, EnvConfig(meta["env"]["env_id"], meta["env"]["env_kwargs"])


def trace(folder: Path, config: EnvConfig, sounds: str, ids: list[int]) -> None:
    config = config.for_condition(Condition(sounds, "clean", "test"))
    agent = make_agent(AgentSpec(str(folder / "final.zip"), config))
    episodes = fixed_episodes(config, max(ids) + 1)
    env = config.make()
    base = env.unwrapped
    try:
        for i in ids:
            obs, info = env.reset(options={"episode": episodes[i]})
            agent.reset(int(base.episode.seed))
            hops = []
            while True:
                hops.append(int(base.scene.hops[base.source.node][base.agent_node]))
                obs, _, terminated, truncated, info = env.step(agent.act(obs, env))
                if terminated or truncated:
                    break
            on, near = sum(h == 0 for h in hops), sum(h <= 1 for h in hops)
            print(f"{sounds} episode {i} ({episodes[i].sound}): success {bool(info['success'])}, "
                  f"{int(info['num_actions'])} steps, {len(hops)} decisions, closest {min(hops)} hops, "
                  f"{on} decisions on the source's node, {near} within a hop")
    finally:
        env.close()


def cross(folder: Path, config: EnvConfig, env_id: str, episodes: int) -> None:
    other = EnvConfig(env_id, config.kwargs)
    agent = AgentSpec(str(folder / "final.zip"), other)
    for result in evaluate([agent], [Condition("heard"), Condition("unheard")], episodes, progress=False):
        records = result.records
        fails = [r for r in records if not r["success"]]
        rate = 100 * np.mean([r["success"] for r in records])
        print(f"{folder.name} on {env_id}, {result.condition.sounds}: SR {rate:.0f} %, "
              f"{sum(r['num_actions'] >= 500 for r in fails)} of {len(fails)} failures at the 500-step limit")


def _loudness(env, node: int) -> float:
    """The summed spectrogram of the episode's target heard at ``node`` (its loudest heading)."""
    return max(
        float(np.sum(env.scene.hear(env._target_key, env._target_clip, env.source.node, node, heading)))
        for heading in (0, 90, 180, 270)
    )


def peak(folder: Path, config: EnvConfig) -> None:
    outcomes = {
        (r["sounds"], r["episode_id"]): r
        for r in json.loads((folder / "evaluation" / "episodes.json").read_text())
        if r["scenario"] == "clean"
    }
    rows = []
    for sounds in ("heard", "unheard"):
        split_config = config.for_condition(Condition(sounds, "clean", "test"))
        count = sum(1 for key in outcomes if key[0] == sounds)
        env = split_config.make()
        base = env.unwrapped
        try:
            for episode in fixed_episodes(split_config, count):
                env.reset(options={"episode": episode})
                source = base.source.node
                neighbours = [int(n) for n in base.scene.neighbors[source] if n >= 0]
                record = outcomes[(sounds, episode.episode_id)]
                outcome = "success" if record["success"] else "limit" if record["num_actions"] >= 500 else "wrong STOP"
                rows.append((outcome, _loudness(base, source) / max(_loudness(base, n) for n in neighbours)))
        finally:
            env.close()
    for outcome in ("success", "wrong STOP", "limit"):
        ratios = [ratio for name, ratio in rows if name == outcome]
        if ratios:
            print(f"{folder.name} {outcome}: {len(ratios)} episodes, median peak ratio {np.median(ratios):.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--log-root", type=Path, default=Path("runs/learning"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("what", choices=("trace", "cross", "peak"))
    parser.add_argument("run")
    parser.add_argument("args", nargs="*")
    args = parser.parse_args()
    torch.set_num_threads(1)
    folder, config = _run(args.log_root, args.run, args.seed)
    if args.what == "trace":
        trace(folder, config, args.args[0], [int(i) for i in args.args[1].split(",")])
    elif args.what == "cross":
        cross(folder, config, args.args[0], int(args.args[1]))
    else:
        peak(folder, config)


if __name__ == "__main__":
    main()
