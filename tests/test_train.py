"""Training runs: interrupted and resumed runs, and runs read from an rl-zoo file."""

from __future__ import annotations

import dataclasses
import glob
import json
from pathlib import Path

import pytest
from stable_baselines3.common.callbacks import BaseCallback

import sb3_davnav  # noqa: F401
from sb3_davnav.algorithms import DAVNavPPO
from sb3_davnav.common.errors import InputError
from sb3_davnav.formats.model_files import read_metadata
from sb3_davnav.training.config import train_config_from_zoo
from sb3_davnav.training.run import run_training

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parent.parent


class KillAt(BaseCallback):
    """Ends the run at a step without the last checkpoint Ctrl-C saves, as SIGKILL would."""

    def __init__(self, step: int) -> None:
        super().__init__()
        self.step = step

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.step:
            raise SystemExit("killed")
        return True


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
    cfg.hyperparams["n_steps"] = 150  # updates at 150, 300, 450 (the cpu recipe's 128 would overshoot 300)
    with pytest.raises(KeyboardInterrupt):
        run_training(cfg, tmp_path, progress=False, trust_model_file=True)  # a callback of this test module
    checkpoint = tmp_path / "checkpoints" / "step_0000000150.zip"
    assert read_metadata(checkpoint)["num_timesteps"] == 150  # 50 unfinished steps are not counted
    cfg = dataclasses.replace(cfg, callbacks=[], final_episodes=1)
    result = run_training(cfg, tmp_path, resume=True, progress=False)
    assert DAVNavPPO.load(result.model_path).num_timesteps == 300
    assert read_metadata(result.model_path)["model"] == "davnav"
    # One TensorBoard run continued across the interruption.
    assert [Path(p).name for p in glob.glob(str(tmp_path / "tb" / "*"))] == ["DAVNavPPO_1"]
    assert (tmp_path / "best" / "best_model.zip").is_file()
    assert {r.label for r in result.results} == {"DAV-Nav (small)", "Random", "Oracle"}
    assert "| DAV-Nav (small) |" in (tmp_path / "evaluation" / "results.md").read_text()
    # A finished run extends from final.zip with a larger step count.
    cfg = dataclasses.replace(cfg, timesteps=450, final_episodes=0)
    assert DAVNavPPO.load(run_training(cfg, tmp_path, resume=True, progress=False).model_path).num_timesteps == 450


def test_a_zoo_run_with_an_extractor_of_one_s_own_is_labelled_by_its_class(tmp_path):
    source = (REPO / "zoo_configs" / "davnav_small.yml").read_text()
    mine = tmp_path / "mine.yml"
    mine.write_text(source.replace(
        "policy_kwargs: \"dict(profile='small', ",
        "policy_kwargs: \"dict(profile='small', features_extractor_class="
        "importlib.import_module('stable_baselines3.common.torch_layers').CombinedExtractor, ",
    ))
    assert mine.read_text() != source, "the zoo file's policy_kwargs line changed: update this test"
    cfg = train_config_from_zoo(mine, "dynamic", trust=True, n_envs=1)
    assert cfg.label == "CombinedExtractor (small)"
    ours = train_config_from_zoo(REPO / "zoo_configs" / "davnav_small.yml", "dynamic", n_envs=1)
    assert ours.label == "DAV-Nav (small)"


def test_train_reads_an_rl_zoo_config(tmp_path):
    cfg = train_config_from_zoo(REPO / "zoo_configs" / "avwan_complex_small.yml", "static", n_envs=1)
    assert cfg.model == "avwan" and cfg.env.env_id == "AVWaN-Small-Static-v0" and cfg.profile == "small"
    assert cfg.env.kwargs["complex_scenarios"] is True and cfg.env.kwargs["waypoint_grid"] == 9
    # The small files follow the cpu recipe: cloning of the oracle, then no PPO by default.
    assert cfg.timesteps == 0 and cfg.n_envs == 1 and cfg.eval_freq == 25_000 and cfg.eval_episodes == 20
    assert cfg.cloning == {"decisions": 20_000, "epochs": 12, "eval_every": 4}
    assert cfg.hyperparams["learning_rate"] == 1e-4 and cfg.hyperparams["ent_coef"] == 0.01
    assert cfg.callbacks == []  # train adds its own metrics and evaluation callbacks
    assert cfg.label == "AV-WaN (small) + complex"


def test_a_config_is_checked_once_when_made_and_an_env_built_before_it_runs(tmp_path, tiny_run):
    with pytest.raises(ValueError, match="timesteps must be an integer >= 1, got 0"):
        tiny_run(timesteps=0)
    with pytest.raises(ValueError, match=r"final_episodes must be an integer in \[0, 1000\], got 1001"):
        tiny_run(final_episodes=1001)
    with pytest.raises(TypeError, match=r"n_envs must be an integer in \[1, \d+\], got 1.5"):
        tiny_run(n_envs=1.5)
    cfg = tiny_run()
    with pytest.raises(dataclasses.FrozenInstanceError):  # a changed run is a new config, checked as it is made
        cfg.vec_env = "threads"
    with pytest.raises(ValueError, match="vec_env must be one of"):
        dataclasses.replace(cfg, vec_env="threads")
    cfg.env.kwargs["move_probability"] = 2.0  # a bad env kwarg, found by building one env first
    with pytest.raises(ValueError, match="move_probability"):
        run_training(cfg, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def _steps_of(tb_run: Path, tag: str) -> list[int]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(tb_run))
    events.Reload()
    return [event.step for event in events.Scalars(tag)]


def test_a_killed_run_resumes_past_damaged_files_and_logs_no_step_twice(tmp_path, tiny_run, capsys):
    cfg = tiny_run(timesteps=900, save_freq=300, eval_freq=10**6, callbacks=[{"test_train.KillAt": {"step": 500}}])
    cfg.hyperparams["n_steps"] = 150
    with pytest.raises(SystemExit):
        run_training(cfg, tmp_path, progress=False, trust_model_file=True)  # a callback of this test module
    checkpoints = tmp_path / "checkpoints"
    assert sorted(p.name for p in checkpoints.iterdir()) == ["step_0000000300.zip"]
    # Logged after the checkpoint, then lost with the kill: 450 comes again after the resume.
    assert _steps_of(tmp_path / "tb" / "DAVNavPPO_1", "time/fps") == [150, 300, 450]
    good = (checkpoints / "step_0000000300.zip").read_bytes()
    (checkpoints / "step_0000000450.zip").write_bytes(good[: len(good) // 2])  # a torn newest checkpoint
    partial = checkpoints / ".step_0000000600.zip.partial-k1ll3d00.zip"  # the temp file of a killed write
    partial.write_bytes(good[:100])
    (tmp_path / "best").mkdir(exist_ok=True)
    (tmp_path / "best" / "best_model.json").write_text('{"score": 0.')  # torn by an older version
    cfg = dataclasses.replace(cfg, callbacks=[], timesteps=600)
    capsys.readouterr()
    with pytest.warns(UserWarning, match="best_model.json cannot be read .*JSONDecodeError.*counts as the best so far"):
        result = run_training(cfg, tmp_path, resume=True, progress=False)
    out = capsys.readouterr()
    assert "cannot read" in out.err and "step_0000000450.zip" in out.err
    assert "continuing from step_0000000300.zip" in out.err and "resuming" in out.out
    assert not partial.exists() and "partial file" in out.err
    assert DAVNavPPO.load(result.model_path).num_timesteps == 600
    assert _steps_of(tmp_path / "tb" / "DAVNavPPO_1", "time/fps") == [150, 300, 450, 600]


def test_a_config_error_writes_nothing_so_the_same_folder_can_be_retried(tmp_path, tiny_run, capsys):
    from sb3_davnav.cli import main

    for change, message in (
        (lambda c: c.env.kwargs.update(bogus=1), "unknown env kwarg(s) 'bogus'; allowed: "),
        (lambda c: c.policy_kwargs.update(bogus=1), "unknown policy_kwargs 'bogus' for DAVNavPolicy; allowed: "),
        (lambda c: c.policy_kwargs.update(hidden_size="big"), "the model cannot be built"),
    ):
        cfg = tiny_run()
        change(cfg)
        with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
            run_training(cfg, tmp_path / "run", progress=False)
        assert not (tmp_path / "run" / "run.json").exists()
    with pytest.raises(InputError, match="device must be a torch device"):  # refused as the config is made
        tiny_run(device="tpu")
    config = tmp_path / "bad.yml"
    config.write_text(json.dumps({"DynamicAudioGoal-v0": {
        "policy": "DAVNavPolicy", "n_timesteps": 10, "env_kwargs": {"action_space": "waypoints", "size": 3},
    }}))
    for argv in (["--config", str(config)], ["--device", "tpu"]):
        assert main(["train", *argv, "--log-dir", str(tmp_path / "cli"), "--vec-env", "dummy", "--n-envs", "1"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and ("'size'" in err or "'tpu'" in err), err
        assert not (tmp_path / "cli" / "run.json").exists()


def test_a_run_starts_from_another_run_s_policy_without_cloning(tmp_path, tiny_run, tiny_model, capsys):
    import torch as th

    from sb3_davnav.common.errors import ModelFileError
    from sb3_davnav.formats.model_files import load_model, load_policy_parameters
    from sb3_davnav.training.config import train_config
    from sb3_davnav.training.run import build_model, make_training_env

    start = load_model(tiny_model).policy.state_dict()
    cfg = tiny_run(timesteps=4, init_policy=str(tiny_model), cloning={"decisions": 50})
    cfg.hyperparams.update(n_steps=4, batch_size=4)
    env = make_training_env(cfg.resolve(), seed=0)
    fresh = build_model(dataclasses.replace(cfg, init_policy=None).resolve(), env, tmp_path / "tb")
    assert not all(th.equal(fresh.policy.state_dict()[k], v) for k, v in start.items())
    load_policy_parameters(fresh, tiny_model)  # every tensor the start's
    assert all(th.equal(fresh.policy.state_dict()[k], v) for k, v in start.items())
    started = build_model(cfg.resolve(), env, tmp_path / "tb")  # build_model starts from cfg.init_policy itself
    assert all(th.equal(started.policy.state_dict()[k], v) for k, v in start.items())
    env.close()
    result = run_training(cfg, tmp_path / "tuned", progress=False)
    assert "starting from the policy of" in capsys.readouterr().out
    assert not (tmp_path / "tuned" / "cloning.json").exists()  # its cloning was skipped
    assert load_model(result.model_path).num_timesteps == 4
    assert json.loads((tmp_path / "tuned" / "run.json").read_text())["init_policy"] == str(tiny_model)
    # A start of another kind is refused naming the file, before the folder is written.
    other = train_config("avnav", map_size=32, max_episode_steps=6, timesteps=4, n_envs=1, vec_env="dummy",
                         eval_freq=0, final_episodes=0, cloning={}, init_policy=str(tiny_model))
    with pytest.raises(ModelFileError, match="holds a DAVNavPolicy, not the AVNavPolicy"):
        run_training(other, tmp_path / "other", progress=False)
    assert not (tmp_path / "other").exists()
    with pytest.raises(InputError, match="timesteps=0 with init_policy"):
        tiny_run(timesteps=0, init_policy=str(tiny_model), cloning={"decisions": 50})
