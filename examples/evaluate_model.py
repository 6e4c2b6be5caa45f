"""Evaluate a saved model with the random and oracle baselines on the fixed test episodes,
and print the table in the thesis's layout (``python examples/evaluate_model.py MODEL.zip``)."""
import os
import sys

from sb3_davnav.evaluation import AgentSpec, evaluate, markdown_tables, write_results
from sb3_davnav.model_files import read_env_config
from sb3_davnav.model_kinds import Condition

TINY = os.environ.get("SB3_DAVNAV_EXAMPLE_TINY") == "1"  # the test suite's smoke run

if __name__ == "__main__":  # evaluate() starts worker processes: keep the guard
    path = sys.argv[1] if len(sys.argv) > 1 else "runs/example/davnav.zip"
    env, metadata = read_env_config(path)  # the env the model was trained in, from the file
    agents = [AgentSpec(path, env, metadata.get("label", "model")), AgentSpec("random", env), AgentSpec("oracle", env)]
    conditions = [Condition(sounds, "clean", "test") for sounds in ("heard", "unheard")]
    results = evaluate(agents, conditions, num_episodes=2 if TINY else 200, workers=2)
    print(markdown_tables(results))
    for result in results:
        print(f"{result.label:>16} {result.condition.sounds:>8}: {result.summary}")
    print(write_results(results, "runs/example/evaluation"))
