"""``sb3-davnav tune``: Optuna trials that keep the model's profile, pruned on the navigation
evaluation, in a storage that several processes share."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import optuna
import pytest

from sb3_davnav.cli import main
from sb3_davnav.tune import TuneConfig, sample_hyperparams
from sb3_davnav.zoo import check_hyperparams

REPO = Path(__file__).resolve().parent.parent


def test_the_search_space_gives_ppo_arguments_a_cpu_finishes():
    for n_steps, minibatches in ((32, 1), (256, 4)):
        params = {"n_steps": n_steps, "minibatches": minibatches, "n_epochs": 8, "learning_rate": 1e-4,
                  "clip_range": 0.2, "ent_coef": 0.01, "gamma": 0.99, "gae_lambda": 0.95}
        sampled = sample_hyperparams(optuna.trial.FixedTrial(params), n_envs=4)
        check_hyperparams(sampled, "test")  # all DAVNavPPO arguments; no policy_kwargs
        assert sampled["batch_size"] * minibatches == n_steps * 4 and "policy_kwargs" not in sampled


def test_a_bad_setting_is_one_line_naming_it(capsys):
    assert main(["tune", "--storage", "optuna.db"]) == 2
    assert "storage must be an Optuna RDB URL (sqlite:///FILE.db" in capsys.readouterr().err
    assert main(["tune", "--pruner", "hyperband"]) == 2
    assert "pruner must be one of ['median', 'none'], got 'hyperband'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="model must be one of"):
        TuneConfig(model="ppo")


@pytest.mark.slow
def test_two_processes_share_one_sqlite_study(tmp_path):
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    tiny = ["--trials", "1", "--timesteps", "32", "--max-n-steps", "32", "--evaluations", "2", "--eval-episodes", "1",
            "--n-envs", "1", "--vec-env", "dummy", "--map-size", "32", "--max-episode-steps", "6", "--storage", storage,
            "--study-name", "shared"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    workers = [
        subprocess.Popen([sys.executable, "-m", "sb3_davnav", "tune", *tiny, "--log-dir", str(tmp_path / f"p{i}")],
                         cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for i in range(2)
    ]
    for worker in workers:
        out, err = worker.communicate(timeout=400)
        assert worker.returncode == 0, err[-2000:]
        assert "the study 'shared' holds" in out
    study = optuna.load_study(study_name="shared", storage=storage)
    trials = study.get_trials()
    assert len(trials) == 2 and all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
    for t in trials:
        # Two evaluations reported (the pruning points), the last one the trial's value.
        assert len(t.intermediate_values) == 2 and t.value == t.intermediate_values[max(t.intermediate_values)]
        assert t.user_attrs["primary"] == "dspl" and 0.0 <= t.user_attrs["success"] <= 1.0
    saved = json.loads((tmp_path / "p0" / "tune.json").read_text())
    assert saved["profile"] == "small" and saved["storage"] == storage
