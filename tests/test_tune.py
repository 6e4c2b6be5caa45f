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
from sb3_davnav.common.errors import InputError
from sb3_davnav.formats.zoo import check_hyperparams
from sb3_davnav.training.tune import TuneConfig, sample_hyperparams, trial_seeded_sampler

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


def _draws(study_params):
    return [{k: round(v, 12) if isinstance(v, float) else v for k, v in params.items()} for params in study_params]


def test_the_sampler_is_repeatable_by_seed_in_one_process_or_several():
    optuna.logging.set_verbosity(optuna.logging.WARNING)

    def objective(trial):
        return sample_hyperparams(trial, n_envs=4)["learning_rate"] * 1e3 + trial.suggest_float("x", 0, 1)

    def one_process(seed):
        study = optuna.create_study(sampler=trial_seeded_sampler(seed), direction="maximize")
        study.optimize(objective, n_trials=8)  # past the 5 random startup trials: TPE's own draws too
        return _draws([t.params for t in study.trials])

    assert one_process(3) == one_process(3) and one_process(3) != one_process(4)
    # Two processes taking turns on one storage draw what one process draws.
    storage = optuna.storages.InMemoryStorage()
    studies = [optuna.create_study(study_name="s", storage=storage, sampler=trial_seeded_sampler(3),
                                   direction="maximize", load_if_exists=True) for _ in range(2)]
    for i in range(8):
        studies[i % 2].optimize(objective, n_trials=1)
    assert _draws([t.params for t in studies[0].trials]) == one_process(3)


def test_a_start_policy_and_a_cloning_exclude_each_other():
    with pytest.raises(InputError, match="clone_decisions and init_policy exclude each other"):
        TuneConfig(init_policy="runs/x/cloned.zip", clone_decisions=100)
    with pytest.raises(InputError, match="clone_decisions must be an integer >= 0"):
        TuneConfig(clone_decisions=-1)


def test_a_trial_whose_updates_are_all_value_warmup_is_refused_or_pruned_naming_both(tmp_path):
    from sb3_davnav.training import tune

    # The cpu recipe warms the value head up for 30 updates: 4 envs x 32 steps x 30 = 3,840 steps.
    short = TuneConfig(timesteps=3840, init_policy="runs/x/cloned.zip", storage=f"sqlite:///{tmp_path / 's.db'}")
    with pytest.raises(InputError, match=r"30 PPO update\(s\), no more than the recipe's value_warmup=30") as refused:
        tune._study_start(short, tmp_path)
    assert "give --timesteps more than 3,840" in str(refused.value)
    enough = TuneConfig(timesteps=3841, init_policy="runs/x/cloned.zip")
    assert tune._warmup_problem(enough, 30, 32, 4) is None
    # A longer rollout drawn for a trial makes fewer updates: that trial is pruned, and says why.
    assert "8 PPO update(s), no more than the recipe's value_warmup=30" in tune._warmup_problem(enough, 30, 128, 4)
    assert tune.ppo_updates(3841, 32, 4) == 31


@pytest.mark.slow
def test_two_processes_share_one_sqlite_study_and_one_cloned_start(tmp_path):
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    # 992 steps: 31 PPO updates of 32, one more than the cpu recipe's 30 critic-only ones (tune refuses fewer).
    tiny = ["--trials", "1", "--timesteps", "992", "--max-n-steps", "32", "--evaluations", "2", "--eval-episodes", "1",
            "--n-envs", "1", "--vec-env", "dummy", "--map-size", "32", "--max-episode-steps", "6", "--storage", storage,
            "--study-name", "shared", "--clone-decisions", "40"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    workers = [
        subprocess.Popen([sys.executable, "-m", "sb3_davnav", "tune", *tiny, "--log-dir", str(tmp_path / f"p{i}")],
                         cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for i in range(2)
    ]
    outs = []
    for worker in workers:
        out, err = worker.communicate(timeout=400)
        assert worker.returncode == 0, err[-2000:]
        assert "the study 'shared' holds" in out
        outs.append(out)
    # One cloning for the study, beside its storage; both processes' trials start from it.
    assert sum("cloning the oracle once for the study" in out for out in outs) == 1
    assert (tmp_path / "shared.cloned.zip").is_file()
    study = optuna.load_study(study_name="shared", storage=storage)
    trials = study.get_trials()
    assert len(trials) == 2 and all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
    for t in trials:
        # Two evaluations reported (the pruning points), the last one the trial's value.
        assert len(t.intermediate_values) == 2 and t.value == t.intermediate_values[max(t.intermediate_values)]
        assert t.user_attrs["primary"] == "dspl" and 0.0 <= t.user_attrs["success"] <= 1.0
        # What it trained with, batch_size included: the entries of a zoo file.
        hyperparams = t.user_attrs["hyperparams"]
        assert hyperparams["batch_size"] * t.params["minibatches"] == hyperparams["n_steps"]
        check_hyperparams(hyperparams, "test")
    # trials.json: the start and its score, and every process's trials (the last writer's file has both).
    files = [json.loads((tmp_path / f"p{i}" / "trials.json").read_text()) for i in range(2)]
    full = max(files, key=lambda data: len(data["trials"]))
    assert full["start_policy"] == str(tmp_path / "shared.cloned.zip") and 0.0 <= full["start_score"] <= 1.0
    assert sorted(t["number"] for t in full["trials"]) == [0, 1]
    assert len({t["process"] for t in full["trials"]}) == 2
    saved = json.loads((tmp_path / "p0" / "tune.json").read_text())
    assert saved["profile"] == "small" and saved["storage"] == storage
