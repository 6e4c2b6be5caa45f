"""Benchmark your own agent: a features extractor of your own (``TinyAV`` below, in this
file), trained by the learning benchmark's cpu recipe (cloning the shortest-path oracle) as a
run of a plan of your own, evaluated on the benchmark's fixed test episodes, then compared
with DAV-Nav's kept runs (``davnav-dynamic``, three seeds) on the same episodes, with the
report's paired 95 % intervals.

    python examples/own_agent.py                       # 40,000 decisions, 100 test episodes: ~25 min, 2 cores
    python examples/own_agent.py --decisions 60 --epochs 1 --episodes 2   # a try in a minute or two

The same from the command line (the class must be importable: run it from this folder, or
put the file's folder on PYTHONPATH)::

    sb3-davnav bench learning --config runs/own_agent/plan.yml --trust-model-file \\
        --log-root runs/own_agent/runs --summaries runs/own_agent/kept --output runs/own_agent/report.md
    sb3-davnav compare runs/own_agent/kept/tinyav-dynamic --against davnav-dynamic

``--trust-model-file`` admits the class: the plan names it by its dotted path, which imports
and runs this file's code (docs/guide/own-agent.md).
"""
import argparse
from pathlib import Path

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

REPO = Path(__file__).resolve().parent.parent


class TinyAV(BaseFeaturesExtractor):
    """Depth (pooled 4x) and the binaural spectrogram, each flattened into an MLP embedding:
    an extractor that knows nothing of the package (it takes no ``profile``)."""

    def __init__(self, observation_space: spaces.Dict, features_dim: int = 64) -> None:
        super().__init__(observation_space, 2 * features_dim)
        depth = observation_space["depth"].shape  # (height, width, 1)
        pooled = (depth[0] // 4) * (depth[1] // 4) * depth[2]
        audio = int(np.prod(observation_space["spectrogram"].shape))
        self.pool = nn.AvgPool2d(4)
        self.depth = nn.Sequential(nn.Flatten(), nn.Linear(pooled, features_dim), nn.ReLU())
        self.audio = nn.Sequential(nn.Flatten(), nn.Linear(audio, features_dim), nn.ReLU())

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        depth = self.pool(observations["depth"].permute(0, 3, 1, 2))  # channels first for the pooling
        return th.cat([self.depth(depth), self.audio(observations["spectrogram"])], dim=1)


PLAN = """\
# A plan of one run: DAV-Nav's policy (GRU core, waypoint actor) on TinyAV's features,
# cloned from the oracle by the cpu recipe, on the dynamic task; its row named by its label.
final_episodes: {episodes}
eval_episodes: 0
baselines: []
runs:
  tinyav-dynamic:
    model: davnav
    task: dynamic
    label: TinyAV (mine)
    policy_kwargs:
      features_extractor_class: own_agent.TinyAV
      features_extractor_kwargs: {{features_dim: 64}}
    cloning: {{decisions: {decisions}, epochs: {epochs}}}
"""

if __name__ == "__main__":  # the evaluation starts worker processes: keep the guard
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--decisions", type=int, default=40_000, help="decisions cloned (default 40,000)")
    parser.add_argument("--epochs", type=int, default=12, help="cloning epochs (default 12)")
    parser.add_argument("--episodes", type=int, default=100, help="test episodes per sound split (default 100)")
    parser.add_argument("--output", default="runs/own_agent", help="the plan, runs, summaries and report")
    parser.add_argument("--against", default="davnav-dynamic", help="the kept run to compare with")
    parser.add_argument("--kept", default=str(REPO / "docs" / "results" / "runs"),
                        help="where the benchmark's runs are kept (default: this checkout's docs/results/runs)")
    args = parser.parse_args()
    from sb3_davnav.cli import main

    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    (out / "plan.yml").write_text(PLAN.format(episodes=args.episodes, decisions=args.decisions, epochs=args.epochs))
    code = main(["bench", "learning", "--config", str(out / "plan.yml"), "--trust-model-file",
                 "--log-root", str(out / "runs"), "--summaries", str(out / "kept"), "--output", str(out / "report.md")])
    if code == 0:
        code = main(["compare", str(out / "kept" / "tinyav-dynamic"), "--against", args.against,
                     "--summaries", args.kept, "--json", str(out / "compare.json")])
    raise SystemExit(code)
