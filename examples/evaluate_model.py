"""Evaluate a saved model with the random and oracle baselines on the fixed test episodes,
and print the table in the thesis's layout.

    python examples/evaluate_model.py MODEL.zip --episodes 50 --output runs/example/evaluation

MODEL may be a run folder too (rl-zoo's ``logs/ppo_lstm/ENV_ID_1`` or ``sb3-davnav
train``'s): its final model, as rl-zoo's enjoy loads.
"""
import argparse
from pathlib import Path

from sb3_davnav.envs.kinds import Condition
from sb3_davnav.evaluation.evaluate import AgentSpec, evaluate, markdown_tables, write_results
from sb3_davnav.formats.model_files import read_env_config, resolve_model_path

if __name__ == "__main__":  # evaluate() starts worker processes: keep the guard
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", nargs="?", default="runs/example/davnav.zip", help="model file or run folder")
    parser.add_argument("--episodes", type=int, default=200, help="test episodes per sound split (default 200)")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    parser.add_argument("--output", help="folder of results.md/csv and episodes.json (default: beside the model)")
    args = parser.parse_args()
    path, note = resolve_model_path(args.model)
    if note:
        print(note)
    env, metadata = read_env_config(path)  # the env the model was trained in, from the file
    agents = [AgentSpec(str(path), env, metadata.get("label", "model")), AgentSpec("random", env),
              AgentSpec("oracle", env)]
    conditions = [Condition(sounds, "clean", "test") for sounds in ("heard", "unheard")]
    results = evaluate(agents, conditions, num_episodes=args.episodes, workers=args.workers)
    print(markdown_tables(results))
    for result in results:
        print(f"{result.label:>16} {result.condition.sounds:>8}: {result.summary}")
    print(write_results(results, args.output or Path(path).parent / "evaluation"))
