"""The workflow: fixed episode sets, baselines, parallel evaluation, thesis tables, model
files and their env, train / resume / evaluate / record / quickstart, and bad input."""

from __future__ import annotations

import csv
import glob
import json
import subprocess
import sys
from collections import OrderedDict
from pathlib import Path

import pytest
import torch
import yaml
from stable_baselines3.common.callbacks import BaseCallback

import sb3_davnav  # noqa: F401
from sb3_davnav import cli
from sb3_davnav.algorithms import DAVNavPPO
from sb3_davnav.evaluation import (
    AgentSpec,
    Condition,
    EnvConfig,
    EvaluationResult,
    ModelFileError,
    OracleAgent,
    RandomAgent,
    check_model_fits_env,
    env_config_for,
    evaluate,
    evaluate_in_process,
    fixed_episodes,
    load_model,
    markdown_tables,
    read_env_config,
    read_metadata,
    save_model,
    summarize,
    write_results,
)
from sb3_davnav.workflow import run_training, train_config

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parent.parent


def _tiny_run(**settings):
    base = dict(
        map_size=32, max_episode_steps=6, timesteps=150, n_envs=1, vec_env="dummy", eval_freq=0,
        eval_episodes=1, save_freq=150, final_episodes=0, workers=1,
    )
    base.update(settings)
    return train_config("davnav", **base)


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    """A DAV-Nav model file trained for one rollout (with its env in the file)."""
    log_dir = tmp_path_factory.mktemp("tiny_run")
    result = run_training(_tiny_run(), log_dir, progress=False)
    return result.model_path


# ---------------------------------------------------------------------------- episodes
@pytest.mark.parametrize("task, scenario", [("static", "clean"), ("dynamic", "complex")])
def test_fixed_episodes_are_the_envs_own_fixed_set(task, scenario):
    config = env_config_for("avnav", task=task).for_condition(Condition("unheard", scenario, "val"))
    ours = fixed_episodes(config, 4)
    env = config.make(episodes="fixed")
    for episode in ours:
        env.reset()
        assert env.unwrapped.episode == episode
    assert all(e.dynamic == (task == "dynamic") for e in ours)
    assert all(e.sound in env.unwrapped.bank.names("val") for e in ours)  # unheard on val: val sounds


def test_condition_picks_sounds_that_training_never_used():
    assert Condition("heard", "clean", "test").sound_split == "heard"
    assert Condition("unheard", "clean", "test").sound_split == "unheard"
    assert Condition("unheard", "clean", "val").sound_split == "val"
    with pytest.raises(ValueError, match="sounds"):
        Condition("loud")
    config = env_config_for("davnav", complex_scenarios=True).for_condition(Condition("heard", "clean", "test"))
    assert config.kwargs["complex_scenarios"] is False and config.kwargs["split"] == "test"
    assert config.kwargs["maps"] == ["geometric"] and config.kwargs["waypoint_grid"] == 3


def test_oracle_walks_shortest_paths_and_random_is_reproducible():
    config = env_config_for("avnav", task="static").for_condition(Condition("heard", "clean", "test"))
    episodes = fixed_episodes(config, 8)
    oracle, _ = evaluate_in_process(OracleAgent(), config, episodes)
    assert all(r["success"] == 1.0 for r in oracle)
    # Shortest paths on the grid: SPL is exactly 1, the path is the start geodesic.
    assert all(r["spl"] == pytest.approx(1.0) for r in oracle)
    assert all(r["path_length"] == pytest.approx(r["geodesic_start"]) for r in oracle)
    first, _ = evaluate_in_process(RandomAgent(seed=3), config, episodes)
    again, _ = evaluate_in_process(RandomAgent(seed=3), config, episodes)
    assert first == again
    assert summarize(first)["spl"] < summarize(oracle)["spl"]


def test_parallel_evaluation_gives_the_same_records_as_one_process():
    config = env_config_for("davnav", map_size=32, max_episode_steps=12)
    agents = [AgentSpec("random", config, seed=1), AgentSpec("oracle", config)]
    conditions = [Condition("heard", "clean", "val"), Condition("unheard", "complex", "val")]
    serial = evaluate(agents, conditions, num_episodes=3, workers=1, progress=False)
    parallel = evaluate(agents, conditions, num_episodes=3, workers=2, progress=False)
    assert [r.records for r in serial] == [r.records for r in parallel]
    assert [(r.label, r.condition) for r in serial] == [
        ("Random", conditions[0]), ("Random", conditions[1]), ("Oracle", conditions[0]), ("Oracle", conditions[1])
    ]


# ---------------------------------------------------------------------------- tables
def _result(label, task, sounds, scenario, records):
    env = EnvConfig(f"{'Dynamic' if task == 'dynamic' else ''}AudioGoal-v0", {"scenes": "mp3d_like"})
    return EvaluationResult(label, label.lower(), env, Condition(sounds, scenario, "test"), records)


def _records(*rows):
    keys = ("success", "spl", "sna", "dspl", "dsna")
    base = {"num_actions": 10, "decisions": 5, "path_length": 3.0, "reward": 1.0, "collisions": 0}
    return [{"episode_id": i, **base, **dict(zip(keys, row))} for i, row in enumerate(rows)]


def test_tables_follow_the_thesis_layout():
    results = [
        _result("Ours", "static", "heard", "clean", _records((1, 0.8, 0.5, 0.7, 0.4), (0, 0, 0, 0, 0))),
        _result("Ours", "static", "unheard", "clean", _records((1, 0.6, 0.3, 0.6, 0.2))),
        _result("Ours", "static", "heard", "complex", _records((0, 0, 0, 0, 0))),
        _result("Ours", "dynamic", "heard", "clean", _records((1, 0.9, 0.6, 0.5, 0.25))),
    ]
    text = markdown_tables(results)
    blocks = text.strip().split("\n\n")
    assert len(blocks) == 3 * 2  # (title, table) per (task, scenario)
    static_clean = blocks[1].splitlines()
    assert static_clean[0] == "| Model | Heard SPL | Heard SR | Heard SNA | Unheard SPL | Unheard SR | Unheard SNA |"
    # Means in percent: SPL (0.8 + 0) / 2, SR 1/2, SNA 0.5/2; unheard 60, 100, 30.
    assert static_clean[2] == "| Ours | 40.0 | 50.0 | 25.0 | 60.0 | 100.0 | 30.0 |"
    assert "static AudioGoal, complex audio".lower() in blocks[2].lower()
    dynamic = blocks[5].splitlines()
    assert dynamic[0] == "| Model | Heard DSPL | Heard SR | Heard DSNA |"
    assert dynamic[2] == "| Ours | 50.0 | 100.0 | 25.0 |"
    assert "mp3d_like, test scenes" in blocks[4]


def test_results_files_hold_means_and_every_episode(tmp_path):
    results = [
        _result("Ours", "dynamic", "heard", "clean", _records((1, 0.9, 0.6, 0.5, 0.25), (0, 0, 0, 0, 0))),
        _result("Oracle", "dynamic", "heard", "clean", _records((1, 1, 1, 0.9, 0.9))),
    ]
    paths = write_results(results, tmp_path / "out")
    rows = list(csv.DictReader(paths["csv"].open()))
    assert [r["model"] for r in rows] == ["Ours", "Oracle"]
    assert float(rows[0]["dspl"]) == pytest.approx(0.25) and float(rows[0]["success"]) == pytest.approx(0.5)
    assert rows[0]["task"] == "dynamic" and rows[0]["scenes"] == "mp3d_like" and rows[0]["episodes"] == "2"
    episodes = json.loads(paths["episodes"].read_text())
    assert len(episodes) == 3 and episodes[2]["model"] == "Oracle" and episodes[2]["dspl"] == 0.9
    assert paths["markdown"].read_text() == markdown_tables(results)


# ---------------------------------------------------------------------------- model files
@pytest.mark.parametrize("model", ["avnav", "avwan", "davnav"])
def test_a_model_files_env_is_stored_or_inferred(tmp_path, model):
    config = env_config_for(model, scenes="mp3d_like", map_size=40)
    env = config.make_vec(1)
    policy = {"avnav": "AVNavPolicy", "avwan": "AVWaNPolicy", "davnav": "DAVNavPolicy"}[model]
    agent = DAVNavPPO(policy, env, n_steps=8, policy_kwargs={"profile": "small"})
    stored = save_model(agent, tmp_path / "with.zip", {**config.to_json(), "label": "mine"})
    env_cfg, meta = read_env_config(stored)
    assert env_cfg == config and meta["label"] == "mine"
    agent.save(tmp_path / "plain.zip")  # no metadata: the env is read off the model's spaces
    inferred, meta = read_env_config(tmp_path / "plain.zip")
    assert {k: inferred.kwargs[k] for k in config.kwargs} == config.kwargs and meta["model"] == model
    assert inferred.make().observation_space == config.make().observation_space
    check_model_fits_env(load_model(tmp_path / "plain.zip"), inferred.make())


def test_rl_zoo_run_folders_give_the_env_kwargs(tmp_path):
    config = env_config_for("davnav", map_size=24)
    agent = DAVNavPPO("DAVNavPolicy", config.make_vec(1), n_steps=8, policy_kwargs={"profile": "small"})
    run = tmp_path / "ppo_lstm" / "AudioGoal-v0_1"
    (run / "AudioGoal-v0").mkdir(parents=True)
    agent.save(run / "AudioGoal-v0.zip")
    # As rl-zoo writes them: yaml.dump of OrderedDicts.
    env_kwargs = {"action_space": "waypoints", "maps": ["geometric"], "map_size": 24, "scenes": "replica_like"}
    saved = OrderedDict([("env_kwargs", env_kwargs), ("n_envs", 5)])
    (run / "AudioGoal-v0" / "config.yml").write_text(yaml.dump(saved))
    (run / "AudioGoal-v0" / "args.yml").write_text(yaml.dump(OrderedDict([("env_kwargs", None), ("seed", 0)])))
    env_cfg, meta = read_env_config(run / "AudioGoal-v0.zip")
    assert env_cfg.env_id == "AudioGoal-v0" and env_cfg.kwargs["map_size"] == 24 and meta["source"] == "rl-zoo"
    assert meta["label"] == "DAV-Nav (small)"


def test_wrong_model_files_are_refused(tmp_path, tiny_model):
    text = tmp_path / "notes.zip"
    text.write_text("not a model")
    with pytest.raises(ModelFileError, match="not a Stable-Baselines3 model file"):
        load_model(text)
    with pytest.raises(ModelFileError, match="does not exist"):
        load_model(tmp_path / "missing.zip")
    from stable_baselines3 import PPO

    PPO("MlpPolicy", "CartPole-v1", n_steps=8, batch_size=8).save(tmp_path / "cartpole.zip")
    with pytest.raises(ModelFileError, match="not a recurrent navigation policy"):
        load_model(tmp_path / "cartpole.zip")
    model = load_model(tiny_model)
    with pytest.raises(ModelFileError, match="expects observations"):
        check_model_fits_env(model, env_config_for("avnav").make())


# ---------------------------------------------------------------------------- training
class InterruptAt(BaseCallback):
    """Raises KeyboardInterrupt at a step, as Ctrl-C would."""

    def __init__(self, step: int) -> None:
        super().__init__()
        self.step = step

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.step:
            raise KeyboardInterrupt
        return True


def test_an_interrupted_run_resumes_from_its_last_update_and_extends(tmp_path):
    cfg = _tiny_run(timesteps=300, eval_freq=150, callbacks=[{"test_workflow.InterruptAt": {"step": 200}}])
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
    from sb3_davnav.workflow import train_config_from_zoo

    cfg = train_config_from_zoo(REPO / "zoo_configs" / "avwan_complex_small.yml", "static", n_envs=1)
    assert cfg.model == "avwan" and cfg.env.env_id == "AudioGoal-v0" and cfg.profile == "small"
    assert cfg.env.kwargs["complex_scenarios"] is True and cfg.env.kwargs["waypoint_grid"] == 9
    assert cfg.timesteps == 1_000_000 and cfg.n_envs == 1 and cfg.eval_freq == 50_000
    assert cfg.hyperparams["learning_rate"] == "lin_2.5e-4" and cfg.hyperparams["ent_coef"] == 0.02
    assert cfg.callbacks == []  # train adds its own metrics and evaluation callbacks
    assert cfg.label == "AV-WaN (small) + complex"


# ---------------------------------------------------------------------------- command line
def _cli(capsys, *argv):
    code = cli.main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_evaluate_and_record_from_the_command_line(tmp_path, capsys, tiny_model):
    out = tmp_path / "ev"
    code, stdout, _ = _cli(capsys, "evaluate", str(tiny_model), "random", "oracle", "--episodes", "2",
                           "--scenarios", "clean", "complex", "--workers", "1", "-o", str(out))
    assert code == 0
    table = (out / "results.md").read_text()
    assert table.count("| DAV-Nav (small) |") == 2 and "complex audio" in table and "| Oracle |" in table
    assert len(list(csv.DictReader((out / "results.csv").open()))) == 3 * 2 * 2
    code, stdout, _ = _cli(
        capsys, "record", "oracle", "--like", "davnav", "--episodes", "1", "-o", str(tmp_path / "o.gif")
    )
    assert code == 0 and "1 successful" in stdout
    from PIL import Image

    gif = Image.open(tmp_path / "o.gif")
    assert gif.n_frames > 2 and gif.size[0] > 100
    code, stdout, _ = _cli(capsys, "record", str(tiny_model), "--episodes", "1", "-o", str(tmp_path / "m.mp4"))
    assert code == 0 and (tmp_path / "m.mp4").stat().st_size > 0


def test_train_from_flags_and_from_a_zoo_file_then_resume(tmp_path, capsys):
    run = tmp_path / "avnav"
    tiny = ["--timesteps", "150", "--n-envs", "1", "--vec-env", "dummy", "--eval-freq", "0", "--final-episodes", "0"]
    code, stdout, _ = _cli(capsys, "train", "--model", "avnav", "--task", "static", "--max-episode-steps", "6",
                           *tiny, "--log-dir", str(run))
    assert code == 0 and f"tensorboard --logdir {run / 'tb'}" in stdout
    saved = json.loads((run / "run.json").read_text())
    assert saved["model"] == "avnav" and saved["env"]["env_id"] == "AudioGoal-v0"
    assert saved["hyperparams"] == {"ent_coef": 0.2}  # AV-Nav's entropy coefficient
    meta = read_metadata(run / "final.zip")
    assert meta["env_kwargs"]["action_space"] == "raw" and meta["max_episode_steps"] == 6
    code, _, _ = _cli(capsys, "train", "--resume", "--log-dir", str(run), "--timesteps", "300", "--final-episodes", "0")
    assert code == 0 and DAVNavPPO.load(run / "final.zip").num_timesteps == 300
    code, _, err = _cli(capsys, "train", "--resume", "--log-dir", str(run), "--model", "davnav")
    assert code == 2 and "--model cannot change them" in err
    zoo = tmp_path / "zoo"
    code, _, _ = _cli(capsys, "train", "--config", str(REPO / "zoo_configs" / "avnav_small.yml"), "--task", "static",
                      *tiny, "--log-dir", str(zoo))
    assert code == 0
    saved = json.loads((zoo / "run.json").read_text())
    assert saved["policy"] == "sb3_davnav.policies.AVNavPolicy" and saved["hyperparams"]["clip_range"] == "lin_0.1"
    assert DAVNavPPO.load(zoo / "final.zip").policy.profile == "small"


def test_quickstart_runs_end_to_end(tmp_path, capsys):
    code, stdout, _ = _cli(capsys, "quickstart", "--timesteps", "150", "--n-envs", "1", "--episodes", "1",
                           "--eval-episodes", "1", "--workers", "1", "--log-dir", str(tmp_path / "qs"))
    assert code == 0
    assert f"tensorboard --logdir {tmp_path / 'qs' / 'tb'}" in stdout
    assert (tmp_path / "qs" / "final.zip").is_file() and (tmp_path / "qs" / "evaluation" / "results.md").is_file()
    code, _, err = _cli(capsys, "quickstart", "--log-dir", str(tmp_path / "qs"))
    assert code == 2 and "already holds a run" in err


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.fixture
def bad_inputs(tmp_path, tiny_model):
    zoo = (REPO / "zoo_configs" / "davnav_small.yml").read_text()
    from stable_baselines3 import PPO

    PPO("MlpPolicy", "CartPole-v1", n_steps=8, batch_size=8).save(tmp_path / "cartpole.zip")
    return {
        "missing": str(tmp_path / "missing.yml"),
        "bad_yaml": str(_write(tmp_path / "bad.yml", "DynamicAudioGoal-v0:\n  policy: [unclosed\n")),
        "a_list": str(_write(tmp_path / "list.yml", "- policy\n")),
        "unknown_env": str(_write(tmp_path / "env.yml", "Moving-v0:\n  policy: DAVNavPolicy\n")),
        "bad_kwargs": str(_write(tmp_path / "kw.yml", zoo.replace("dict(profile='small')", "dict(profile=small"))),
        "bad_hp": str(_write(tmp_path / "hp.yml", zoo.replace("n_epochs: 4", "n_epoch: 4"))),
        "bad_scenes": str(_write(tmp_path / "sc.yml", zoo.replace("scenes: replica_like", "scenes: moon"))),
        "text_zip": str(_write(tmp_path / "text.zip", "hello")),
        "cartpole": str(tmp_path / "cartpole.zip"),
        "model": str(tiny_model),
        "zoo": str(REPO / "zoo_configs" / "davnav_small.yml"),
        "empty": str(tmp_path / "empty_run"),
    }


BAD_INPUTS = [
    (["train", "--config", "{missing}"], "does not exist"),
    (["train", "--config", "{bad_yaml}"], "is not valid YAML"),
    (["train", "--config", "{a_list}"], "must map env ids to hyperparameters"),
    (["train", "--config", "{unknown_env}"], "unknown env id 'Moving-v0'"),
    (["train", "--config", "{bad_kwargs}"], "policy_kwargs cannot be evaluated"),
    (["train", "--config", "{bad_hp}"], "unknown hyperparameter(s) n_epoch"),
    (["train", "--config", "{bad_scenes}"], "scenes must be one of"),
    (["train", "--config", "{zoo}", "--model", "avnav"], "--model cannot be combined with --config"),
    (["train", "--model", "ppo"], "model must be one of ['avnav', 'avwan', 'davnav'], got 'ppo'"),
    (["train", "--task", "Moving-v0"], "unknown task or env id 'Moving-v0'"),
    (["train", "--resume", "--log-dir", "{empty}"], "holds no run"),
    (["evaluate", "{text_zip}"], "not a Stable-Baselines3 model file"),
    (["evaluate", "{cartpole}"], "not a recurrent navigation policy"),
    (["evaluate", "{empty}/none.zip"], "does not exist"),
    (["evaluate", "{model}", "--scenes", "mp3d_like"], "expects observations"),
    (["evaluate", "oracle", "--task", "Moving-v0"], "unknown task or env id"),
    (["evaluate", "oracle", "--like", "ppo"], "model must be one of ['avnav', 'avwan', 'davnav'], got 'ppo'"),
    (["evaluate", "oracle", "--scene-split", "val", "--episodes", "501"], "must be an integer in [1, 500], got 501"),
    (["record", "oracle", "-o", "{empty}/video.avi"], "must end in .mp4 or .gif"),
]


@pytest.mark.parametrize("argv, message", BAD_INPUTS, ids=[f"{a[0]}-{m[:24]}" for a, m in BAD_INPUTS])
def test_bad_input_gives_one_line_and_exit_code_2(capsys, bad_inputs, argv, message):
    code, _, err = _cli(capsys, *[a.format(**bad_inputs) for a in argv])
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"sb3-davnav {argv[0]}: error: "), err
    assert message in lines[0]


def test_the_installed_command_exits_2_without_a_traceback(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "sb3_davnav", "evaluate", str(tmp_path / "missing.zip")],
        capture_output=True, text=True, timeout=120,
    )
    assert done.returncode == 2
    assert "Traceback" not in done.stderr and done.stderr.strip().count("\n") == 0
    assert "does not exist" in done.stderr
