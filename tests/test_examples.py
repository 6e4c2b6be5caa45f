"""Every example script runs, shrunk by its own flags (as a user trying it would), and leaves
what it promises."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # every example trains a few steps
EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
# The scripts import this checkout's package, whichever one the interpreter has installed.
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(EXAMPLES.parent), os.environ.get("PYTHONPATH", "")])}


# The flags that shrink a training example to seconds.
TINY = ["--n-steps", "16", "--map-size", "32", "--max-episode-steps", "8"]


def _run(script: str, cwd: Path, *args: str) -> str:
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args], cwd=cwd, env=ENV, capture_output=True, text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def test_train_then_evaluate_a_saved_model(tmp_path):
    out = _run("train_davnav.py", tmp_path, "--decisions", "100", "--epochs", "1", "--timesteps", "96", *TINY,
               "--eval-freq", "32", "--eval-episodes", "1")
    model = tmp_path / "runs" / "example" / "davnav.zip"
    assert model.is_file() and "last evaluation" in out and "cloned: agreement with the oracle" in out
    from sb3_davnav.formats.model_files import load_model

    assert load_model(model).num_timesteps == 128  # --timesteps 96: 2 rollouts of the recipe's 4 envs x 16 steps
    assert list((tmp_path / "runs" / "example").glob("DAVNavPPO_*/events.out.tfevents.*"))
    assert "| DAV-Nav (small) |" in out and _oracle_succeeds(out)  # the validation table, at full length
    out = _run("evaluate_model.py", tmp_path, str(model), "--episodes", "2", "--output", str(tmp_path / "ev"))
    assert "| DAV-Nav (small) |" in out and "| Random |" in out and _oracle_succeeds(out)
    assert "truncated" not in out  # the model's --max-episode-steps 8 trained it; the test task is the thesis's
    episodes = json.loads((tmp_path / "ev" / "episodes.json").read_text())
    assert len(episodes) == 3 * 2 * 2  # agents x sound splits x 2 episodes


def _oracle_succeeds(out: str) -> bool:
    """The table's oracle row reaches every goal (heard SR and unheard SR 100 %): its episodes
    were not cut short by a training shortcut."""
    row = next(line for line in out.splitlines() if line.startswith("| Oracle |"))
    cells = [cell.strip().split(" ")[0] for cell in row.strip("|").split("|")]
    return cells[2] == "100.0" and cells[5] == "100.0"


CLONE = ["--decisions", "100", "--epochs", "1"]


def test_custom_policy_from_the_extractors(tmp_path):
    out = _run("custom_policy.py", tmp_path, *CLONE, "--timesteps", "32", *TINY, "--episodes", "2")
    assert "DAVNavWithAcousticMap" in out and "cloned: agreement with the oracle" in out
    assert "| custom policy |" in out and "| Random |" in out and _oracle_succeeds(out)


def test_a_folder_of_own_wav_sounds(tmp_path):
    out = _run("own_sounds.py", tmp_path, *CLONE, "--timesteps", "32", *TINY, "--episodes", "2")
    assert "SoundBank(folder" in out and "oracle: success 1.0" in out and "cloned: agreement with the oracle" in out
    assert "| DAV-Nav (own sounds) |" in out and _oracle_succeeds(out)
    assert len(list((tmp_path / "runs" / "own_sounds" / "wav").glob("*.wav"))) == 12


def test_an_own_extractor_in_the_benchmark_then_compared_with_davnav(tmp_path):
    # own_agent.py: its TinyAV through bench learning --trust-model-file, then compare against the kept
    # davnav-dynamic, on the first 2 test episodes per split.
    out = _run("own_agent.py", tmp_path, "--decisions", "60", "--epochs", "1", "--episodes", "2")
    assert "| TinyAV (mine) |" in out
    assert "TinyAV (mine) (runs/own_agent/kept/tinyav-dynamic) minus DAV-Nav (small) (davnav-dynamic)" in out
    assert "heard sounds, clean audio (2 paired episodes): SR " in out  # its 2 episodes, against 3 seeds
    rows = json.loads((tmp_path / "runs" / "own_agent" / "compare.json").read_text())
    assert {r["sounds"] for r in rows} == {"heard", "unheard"} and all(len(r["metrics"]["success"]["interval"]) == 2
                                                                       for r in rows)


@pytest.mark.parametrize("script", sorted(p.name for p in EXAMPLES.glob("*.py")))
def test_every_example_is_tested_and_documented(script):
    text = (EXAMPLES / script).read_text()
    assert text.startswith('"""'), f"{script} needs a docstring saying what it shows"
    assert "argparse" in text and "SB3_DAVNAV_EXAMPLE_TINY" not in text, f"{script}: flags, not a hidden variable"
    done = subprocess.run([sys.executable, str(EXAMPLES / script), "--help"], env=ENV, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0 and ("--episodes" in done.stdout or "--eval-episodes" in done.stdout)
    assert script in Path(__file__).read_text()


def test_the_readme_s_python_lines_clone_then_fine_tune(tmp_path):
    # The block a user copies first, shrunk (fewer decisions and steps), runs as it stands. It
    # lives in the training guide's "From Python"; the README shows the same lines.
    guide = (EXAMPLES.parent / "docs" / "guide" / "training.md").read_text()
    block = guide.split("## From Python")[1].split("```python\n")[1].split("```")[0]
    assert block in (EXAMPLES.parent / "README.md").read_text(), "the README's block is not the guide's"
    shrunk = block.replace('{"decisions": 20_000, "epochs": 12}', '{"decisions": 60, "epochs": 1}')
    shrunk = shrunk.replace("model.learn(120_000)", "model.learn(64)").replace("map_size=64", "map_size=32")
    assert shrunk.count("60") and "learn(64)" in shrunk  # the block still has the lines this test shrinks
    script = tmp_path / "readme.py"
    script.write_text(shrunk + "\nprint('timesteps', model.num_timesteps)\n")
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=ENV, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "timesteps 512" in done.stdout  # one rollout of the recipe's 4 envs x 128 steps
    from sb3_davnav.formats.model_files import read_env_config

    env, _metadata = read_env_config(tmp_path / "runs" / "readme" / "davnav.zip")  # what `evaluate` needs
    assert env.env_id == "DynamicAudioGoal-v0" and env.kwargs["map_size"] == 32
