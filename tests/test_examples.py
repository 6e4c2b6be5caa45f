"""Every example script runs, shrunk by SB3_DAVNAV_EXAMPLE_TINY=1, and leaves what it promises."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # every example trains a few steps
EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _run(script: str, cwd: Path, *args: str) -> str:
    env = {**os.environ, "SB3_DAVNAV_EXAMPLE_TINY": "1"}
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def test_train_then_evaluate_a_saved_model(tmp_path):
    out = _run("train_davnav.py", tmp_path, "--timesteps", "96")
    model = tmp_path / "runs" / "example" / "davnav.zip"
    assert model.is_file() and "last evaluation" in out
    from sb3_davnav.model_files import load_model

    assert load_model(model).num_timesteps == 96  # --timesteps: 3 rollouts of 2 envs x 16 steps
    assert list((tmp_path / "runs" / "example").glob("DAVNavPPO_*/events.out.tfevents.*"))
    out = _run("evaluate_model.py", tmp_path, str(model))
    assert "| DAV-Nav (small) |" in out and "| Random |" in out and "| Oracle |" in out
    episodes = json.loads((tmp_path / "runs" / "example" / "evaluation" / "episodes.json").read_text())
    assert len(episodes) == 3 * 2 * 2  # agents x sound splits x 2 episodes


def test_custom_policy_from_the_extractors(tmp_path):
    out = _run("custom_policy.py", tmp_path)
    assert "DAVNavWithAcousticMap" in out and "validation, heard sounds" in out


def test_a_folder_of_own_wav_sounds(tmp_path):
    out = _run("own_sounds.py", tmp_path)
    assert "SoundBank(folder" in out and "oracle: success 1.0" in out
    assert "| DAV-Nav (own sounds) |" in out
    assert len(list((tmp_path / "runs" / "own_sounds" / "wav").glob("*.wav"))) == 12


@pytest.mark.parametrize("script", sorted(p.name for p in EXAMPLES.glob("*.py")))
def test_every_example_is_tested_and_documented(script):
    text = (EXAMPLES / script).read_text()
    assert text.startswith('"""'), f"{script} needs a docstring saying what it shows"
    assert "SB3_DAVNAV_EXAMPLE_TINY" in text, f"{script} needs the tiny mode the test suite runs"
    assert script in Path(__file__).read_text()
