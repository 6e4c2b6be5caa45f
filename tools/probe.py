"""Learning probes: one short training run of the small DAV-Nav with one recipe change,
then its evaluation on the dynamic task's fixed test episodes. Appends a line to
docs/probes.jsonl. Usage: python tools/probe.py NAME [--timesteps N] [--episodes N]"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

PROBES: dict[str, dict] = {}


def probe(name: str, **spec):
    PROBES[name] = spec


BASE_HP = dict(learning_rate=5e-4, clip_range=0.2, n_steps=128, batch_size=256, n_epochs=4, ent_coef=0.01)
# p0: the thesis settings as the quickstart had them (for reference)
probe("p0_thesis", hp={}, env={}, pk={})
# p1: PPO schedule + reward fix (no slack, wrong stop -1? no), scale 1.0
probe("p1_ppo", hp=BASE_HP, env=dict(reward_scale=1.0), pk={})
probe("p2_ppo_noslack", hp=BASE_HP, env=dict(reward_scale=1.0, slack_reward=0.0, wrong_stop_reward=-0.5), pk={})
probe("p3_lognorm", hp=BASE_HP, env=dict(reward_scale=1.0, slack_reward=0.0, wrong_stop_reward=-0.5),
      pk=dict(features_extractor_kwargs=dict(audio_normalization="log")))
probe("p4_curriculum", hp=BASE_HP, env=dict(reward_scale=1.0, slack_reward=0.0, wrong_stop_reward=-0.5),
      pk=dict(features_extractor_kwargs=dict(audio_normalization="log")), curriculum=dict(start_max_hops=6, full_fraction=0.5))

SHAPED = dict(reward_scale=1.0, slack_reward=0.0, wrong_stop_reward=-0.5)
LOG = dict(features_extractor_kwargs=dict(audio_normalization="log"))
probe("p5_cloning", hp={**BASE_HP, "cloning_coef": "lin_1.0"}, env={**SHAPED, "oracle_actions": True}, pk=LOG,
      curriculum=dict(start_max_hops=6, full_fraction=0.5))

probe("p6_imit_md01", hp={**BASE_HP, "cloning_coef": "lin_1.0"}, env={**SHAPED, "oracle_actions": True}, pk=LOG,
      curriculum=dict(start_max_hops=6, full_fraction=0.5))
probe("p7_rl_md01", hp=BASE_HP, env=SHAPED, pk=LOG, curriculum=dict(start_max_hops=6, full_fraction=0.5))

probe("p8_imit_near", hp={**BASE_HP, "cloning_coef": "lin_1.0"}, env={**SHAPED, "oracle_actions": True}, pk=LOG,
      curriculum=dict(start_max_hops=3, min_hops=1, full_fraction=0.6))

CPU_PK = dict(ortho_init=False, features_extractor_kwargs=dict(audio_normalization="log", audio_encoder="spectrum",
                                                                 mask_features=True))
probe("p9_imit_cpu", hp={**BASE_HP, "cloning_coef": "lin_1.0"}, env={**SHAPED, "oracle_actions": True}, pk=CPU_PK,
      curriculum=dict(start_max_hops=3, min_hops=1, full_fraction=0.6))
probe("p10_rl_cpu", hp=BASE_HP, env=SHAPED, pk=CPU_PK, curriculum=dict(start_max_hops=3, min_hops=1, full_fraction=0.6))


def _curve(tb_dir: Path) -> list:
    """(step, nav/success, nav/episode_length) at about ten points of the run."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(tb_dir))
    acc.Reload()
    if "nav/success" not in acc.Tags().get("scalars", []):
        return []
    sr = acc.Scalars("nav/success")
    ln = {e.step: e.value for e in acc.Scalars("nav/episode_length")}
    pick = sr[:: max(1, len(sr) // 10)] + [sr[-1]]
    return [(e.step, round(e.value, 3), round(ln.get(e.step, 0), 1)) for e in pick]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("name", choices=sorted(PROBES))
    parser.add_argument("--timesteps", type=int, default=30_000)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--n-envs", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--task", default="dynamic")
    parser.add_argument("--tag", default="")
    args = parser.parse_args()
    from sb3_davnav.common.threads import set_threads
    from sb3_davnav.training.config import train_config
    from sb3_davnav.training.run import run_training

    spec = PROBES[args.name]
    callbacks = []
    if "curriculum" in spec:
        c = spec["curriculum"]
        callbacks.append({"sb3_davnav.evaluation.callbacks.StartDistanceCurriculum": {
            "full_at_step": int(c["full_fraction"] * args.timesteps), "start_max_hops": c["start_max_hops"],
            "min_hops": c.get("min_hops", 4)}})
    cfg = train_config("davnav", args.task, "replica_like", profile="small", timesteps=args.timesteps,
                       n_envs=args.n_envs, eval_freq=0, save_freq=10**9, final_episodes=args.episodes,
                       seed=args.seed, workers=2, callbacks=callbacks)
    cfg.hyperparams.update(spec.get("hp", {}))
    cfg.env.kwargs.update(spec.get("env", {}))
    cfg.policy_kwargs.update(spec.get("pk", {}))
    name = args.name + (f"-{args.tag}" if args.tag else "")
    log_dir = Path("/tmp/probes") / f"{name}-{int(time.time())}"
    set_threads(None, args.n_envs)
    started = time.time()
    result = run_training(cfg, log_dir, progress=False, baselines=False)
    wall = time.time() - started
    rows = {f"{r.condition.sounds}": r for r in result.results} if result.results else {}
    summary = {"probe": name, "task": args.task, "timesteps": args.timesteps, "seed": args.seed, "n_envs": args.n_envs,
               "wall_min": round(wall / 60, 1), "spec": spec, "log_dir": str(log_dir)}
    for r in result.results:
        summary[f"{r.condition.sounds}"] = {k: round(float(v), 3) for k, v in r.summary.items() if k in ("success", "spl", "dspl", "dsna", "decisions")}
    summary["train_curve"] = _curve(result.tensorboard_dir)
    print(json.dumps(summary))
    with open(Path(__file__).resolve().parents[1] / "docs" / "probes.jsonl", "a") as f:
        f.write(json.dumps(summary) + "\n")


if __name__ == "__main__":
    main()
