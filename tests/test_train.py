"""Training runs: interrupted and resumed runs, and runs read from an rl-zoo file."""

from __future__ import annotations

import glob
from pathlib import Path

import pytest
from stable_baselines3.common.callbacks import BaseCallback

import sb3_davnav  # noqa: F401
from sb3_davnav.algorithms import DAVNavPPO
from sb3_davnav.model_files import read_metadata
from sb3_davnav.train import run_training, train_config_from_zoo

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parent.parent


class InterruptAt(BaseCallback):
    """Raises KeyboardInterrupt at a step, as Ctrl-C would."""

    def __init__(self, step: int) -> None:
        super().__init__()
        self.step = step

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.step:
            raise KeyboardInterrupt
        return True


def test_an_interrupted_run_resumes_from_its_last_update_and_extends(tmp_path, tiny_run):
    cfg = tiny_run(timesteps=300, eval_freq=150, callbacks=[{"test_train.InterruptAt": {"step": 200}}])
    with pytest.raises(KeyboardInterrupt):
        run_training(cfg, tmp_path, progress=False)
    checkpoint = tmp_path / "checkpoints" / "step_0000000150.zip"
    assert read_metadata(checkpoint)["num_timesteps"] == 150  # 50 unfinished steps are not counted
    cfg.callbacks, cfg.final_episodes = [], 1
    result = run_training(cfg, tmp_path, resume=True, progress=False)
    assert DAVNavPPO.load(result.model_path).num_timesteps == 300
    assert read_metadata(result.model_path)["model"] == "davnav"
    # One TensorBoard run continued across the interruption.
    assert [Path(p).name for p in glob.glob(str(tmp_path / "tb" / "*"))] == ["DAVNavPPO_1"]
    assert (tmp_path / "best" / "best_model.zip").is_file()
    assert {r.label for r in result.results} == {"DAV-Nav (small)", "Random", "Oracle"}
    assert "| DAV-Nav (small) |" in (tmp_path / "evaluation" / "results.md").read_text()
    # A finished run extends from final.zip with a larger step count.
    cfg.timesteps, cfg.final_episodes = 450, 0
    assert DAVNavPPO.load(run_training(cfg, tmp_path, resume=True, progress=False).model_path).num_timesteps == 450


def test_train_reads_an_rl_zoo_config(tmp_path):
    cfg = train_config_from_zoo(REPO / "zoo_configs" / "avwan_complex_small.yml", "static", n_envs=1)
    assert cfg.model == "avwan" and cfg.env.env_id == "AVWaN-Small-Static-v0" and cfg.profile == "small"
    assert cfg.env.kwargs["complex_scenarios"] is True and cfg.env.kwargs["waypoint_grid"] == 9
    # The small files follow the cpu recipe: cloning of the oracle, then no PPO by default.
    assert cfg.timesteps == 0 and cfg.n_envs == 1 and cfg.eval_freq == 25_000 and cfg.eval_episodes == 20
    assert cfg.pretrain == {"decisions": 20_000, "epochs": 12, "eval_every": 4}
    assert cfg.hyperparams["learning_rate"] == 1e-4 and cfg.hyperparams["ent_coef"] == 0.01
    assert cfg.callbacks == []  # train adds its own metrics and evaluation callbacks
    assert cfg.label == "AV-WaN (small) + complex"


def test_a_config_checks_its_fields_when_made_and_before_it_runs(tmp_path, tiny_run):
    with pytest.raises(ValueError, match="timesteps must be an integer >= 1, got 0"):
        tiny_run(timesteps=0)
    with pytest.raises(ValueError, match=r"final_episodes must be an integer in \[0, 1000\], got 1001"):
        tiny_run(final_episodes=1001)
    with pytest.raises(TypeError, match="n_envs must be an integer >= 1, got 1.5"):
        tiny_run(n_envs=1.5)
    cfg = tiny_run()
    cfg.vec_env = "threads"  # a config is mutable: run_training checks it again, before writing anything
    with pytest.raises(ValueError, match="vec_env must be one of"):
        run_training(cfg, tmp_path / "run", progress=False)
    cfg.vec_env = "dummy"
    cfg.env.kwargs["move_probability"] = 2.0  # a bad env kwarg, found by building one env first
    with pytest.raises(ValueError, match="move_probability"):
        run_training(cfg, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def test_the_workflow_module_keeps_the_names_scripts_import_from_it():
    from sb3_davnav import record, threads, train, workflow, zoo

    assert workflow.run_training is train.run_training and workflow.train_config is train.train_config
    assert workflow.train_config_from_zoo is train.train_config_from_zoo and workflow.TrainConfig is train.TrainConfig
    assert workflow.load_zoo_config is zoo.load_zoo_config and workflow.record_episodes is record.record_episodes
    assert workflow._set_threads is threads.set_threads  # tools/probe.py
    assert workflow.QUICKSTART_TIMESTEPS == 0 and issubclass(workflow.InputError, ValueError)
