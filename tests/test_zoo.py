"""rl-zoo: the full-profile zoo_configs files hold the thesis's settings, the small ones the
cpu recipe's; every file trains with ``rl_zoo3.train --algo ppo_lstm --gym-packages
sb3_davnav``, logging the nav/ scalars; ``rl_zoo3.enjoy`` plays the result and
``sb3-davnav record`` films it."""

from __future__ import annotations

import glob
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parent.parent
ZOO_FILES = sorted((REPO / "zoo_configs").glob("*.yml"))
TASKS = ("static", "dynamic")
MODEL_IDS = {"avnav": "AVNav", "avwan": "AVWaN", "davnav": "DAVNav"}


def _env_ids(path: Path) -> dict[str, str]:
    """task -> the env id of the file's entry: its model's id (``DAVNav-Small-Dynamic-v0``)."""
    small = "-Small" if "_small" in path.stem else ""
    return {task: f"{MODEL_IDS[path.stem.split('_')[0]]}{small}-{task.capitalize()}-v0" for task in TASKS}


MODELS = {
    "avnav": ("sb3_davnav.policies.AVNavPolicy", {"action_space": "raw"}, 0.2),
    "avwan": (
        "sb3_davnav.policies.AVWaNPolicy",
        {"action_space": "waypoints", "waypoint_grid": 9, "maps": ["geometric", "acoustic"]},
        0.02,
    ),
    "davnav": (
        "sb3_davnav.policies.DAVNavPolicy",
        {"action_space": "waypoints", "waypoint_grid": 3, "maps": ["geometric"]},
        0.02,
    ),
}


def test_there_is_a_file_for_every_model_audio_and_profile():
    names = {p.stem for p in ZOO_FILES}
    expected = {m + c + s for m in MODELS for c in ("", "_complex") for s in ("", "_small")}
    assert names == expected


@pytest.mark.parametrize("path", ZOO_FILES, ids=[p.stem for p in ZOO_FILES])
def test_zoo_files_hold_the_thesis_settings_or_the_cpu_recipe(path):
    from sb3_davnav.training.recipes import RECIPES

    content = yaml.safe_load(path.read_text())
    assert set(content) == set(_env_ids(path).values())
    model = path.stem.split("_")[0]
    policy, env_kwargs, ent_coef = MODELS[model]
    small, complex_ = "_small" in path.stem, "_complex" in path.stem
    for env_id in content:
        hp = content[env_id]
        assert hp["policy"] == policy
        for key, value in env_kwargs.items():
            assert hp["env_kwargs"][key] == value
        assert hp["env_kwargs"].get("complex_scenarios", False) is complex_
        if "maps" in env_kwargs:
            assert hp["env_kwargs"]["map_size"] == (64 if small else 200)
        assert hp["vf_coef"] == 0.5 and hp["max_grad_norm"] == 0.5
        assert hp["gamma"] == 0.99 and hp["gae_lambda"] == 0.95
        names = [c if isinstance(c, str) else next(iter(c)) for c in hp["callback"]]
        assert names[-2] == "sb3_davnav.evaluation.callbacks.NavigationMetricsCallback"
        assert names[-1] == "sb3_davnav.evaluation.callbacks.NavigationEvalCallback"
        if not small:  # FACTS section 2
            assert hp["policy_kwargs"] == "dict(profile='full')"
            assert hp["n_steps"] == 150 and hp["n_envs"] == 5 and hp["batch_size"] == 150 * 5
            assert hp["n_epochs"] == 4 and hp["learning_rate"] == "lin_2.5e-4" and hp["clip_range"] == "lin_0.1"
            assert hp["ent_coef"] == ent_coef
            assert isinstance(hp["n_timesteps"], float) and hp["n_timesteps"] == 7.5e6
            assert len(names) == 2
            continue
        cpu = RECIPES["cpu"]  # the small files follow the recipe (less DAVNavPPO's own terms)
        ppo = {k: v for k, v in cpu.hyperparams.items() if k not in ("cloning_coef", "value_warmup", "value_warmup_lr")}
        # Floats must be floats (PyYAML reads a bare 1e-4 as a string).
        assert isinstance(hp["learning_rate"], float) and {k: hp[k] for k in ppo} == ppo and hp["n_envs"] == cpu.n_envs
        assert hp["n_timesteps"] == cpu.timesteps and hp["env_kwargs"]["oracle_actions"] is True
        extractor = ", ".join(f"{k}={v!r}" for k, v in cpu.extractor_kwargs.items())
        expected = f"dict(profile='small', ortho_init=False, features_extractor_kwargs=dict({extractor}))"
        assert hp["policy_kwargs"] == expected
        assert names[0] == "sb3_davnav.training.dagger.CloneOracleCallback"
        oracle = hp["callback"][0][names[0]]
        assert {k: oracle[k] for k in ("decisions", "epochs", "eval_every")} == {
            k: cpu.cloning[k] for k in ("decisions", "epochs", "eval_every")
        }


# The env kwargs that decide an env's observation and action spaces.
SPACE_KEYS = ("action_space", "waypoint_grid", "maps", "map_size", "acoustic_map_size")


@pytest.mark.parametrize("path", ZOO_FILES, ids=[p.stem for p in ZOO_FILES])
def test_each_entry_s_env_id_alone_builds_its_model_s_env(path):
    """rl-zoo makes its evaluation env (and each Optuna trial's) from the id without the
    file's env_kwargs: the id must carry every kwarg that shapes the spaces."""
    import gymnasium as gym

    import sb3_davnav  # noqa: F401  (registers the ids)

    content = yaml.safe_load(path.read_text())
    for task, env_id in _env_ids(path).items():
        registered = gym.spec(env_id).kwargs
        file_kwargs = content[env_id]["env_kwargs"]
        for key in SPACE_KEYS:
            assert registered.get(key) == file_kwargs.get(key), (env_id, key)
        assert gym.spec(env_id).entry_point.endswith("_make_dynamic" if task == "dynamic" else "_make_static")


def test_a_model_env_id_builds_the_spaces_of_its_kwargs():
    import gymnasium as gym

    from sb3_davnav.envs.kinds import EnvConfig, env_config_for

    by_id = gym.make("AVWaN-Small-Dynamic-v0")
    by_kwargs = env_config_for("avwan", "dynamic", map_size=64).make()
    assert by_id.observation_space == by_kwargs.observation_space and by_id.action_space == by_kwargs.action_space
    assert by_id.unwrapped.dynamic and not gym.make("AVWaN-Small-Static-v0").unwrapped.dynamic
    # kwargs given to gym.make still win over the registered ones.
    assert gym.make("DAVNav-Dynamic-v0", map_size=32).observation_space["geometric_map"].shape[:2] == (32, 32)
    assert EnvConfig("DAVNav-Small-Dynamic-v0").with_task("static").env_id == "DAVNav-Small-Static-v0"
    assert EnvConfig("DAVNav-Small-Dynamic-v0").task == "dynamic"


def _tiny_copy(path: Path, folder: Path) -> Path:
    """The zoo file with a few-step run: one env, 16-step rollouts, the small profile (the
    full one is the same string evaluated the same way), a 32-cell map, six-decision
    episodes, an evaluation every 16 steps; the small files' cloning of the oracle on 20
    decisions for one epoch."""
    content = yaml.safe_load(path.read_text())
    for hp in content.values():
        hp.update(n_timesteps=32, n_envs=1, n_steps=16, batch_size=16)
        hp["policy_kwargs"] = hp["policy_kwargs"].replace("'full'", "'small'")
        hp["env_kwargs"]["max_episode_steps"] = 6
        if "map_size" in hp["env_kwargs"]:
            hp["env_kwargs"]["map_size"] = 32
        evaluation = {"eval_freq": 16, "n_eval_episodes": 1, "verbose": 0}
        hp["callback"][-1] = {"sb3_davnav.evaluation.callbacks.NavigationEvalCallback": evaluation}
        first = hp["callback"][0]
        if isinstance(first, dict) and "sb3_davnav.training.dagger.CloneOracleCallback" in first:
            first["sb3_davnav.training.dagger.CloneOracleCallback"] = {
                "decisions": 20, "epochs": 1, "eval_episodes": 1, "verbose": 0,
            }
    out = folder / path.name
    out.write_text(yaml.safe_dump(content))
    return out


def _zoo_args(config: Path, env_id: str, folder: Path) -> list[str]:
    return [
        "--algo", "ppo_lstm", "--env", env_id, "--gym-packages", "sb3_davnav", "--conf-file", str(config),
        "--eval-freq", "-1", "-tb", str(folder / "tb"), "-f", str(folder / "logs"), "--seed", "0",
        "--num-threads", "1", "--verbose", "0",
    ]


def _tensorboard_tags(folder: Path, env_id: str, part: str = "") -> list[str]:
    """The scalar tags of the run's PPO event files (``part="cloning"``: of the cloning's, beside them)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    (run,) = glob.glob(str(folder / "tb" / env_id / "RecurrentPPO_*"))
    acc = EventAccumulator(os.path.join(run, part) if part else run)
    acc.Reload()
    return acc.Tags()["scalars"]


# Every file once, alternating the static and dynamic entries.
CASES = [(p, _env_ids(p)[TASKS[i % 2]]) for i, p in enumerate(ZOO_FILES)]


@pytest.mark.slow
@pytest.mark.parametrize("path, env_id", CASES, ids=[f"{p.stem}-{e.split('-')[0]}" for p, e in CASES])
def test_every_zoo_file_trains_and_logs_nav_scalars(tmp_path, monkeypatch, path, env_id):
    from rl_zoo3.train import train

    config = _tiny_copy(path, tmp_path)
    # rl_zoo3.train's own entry point, run in this process to save an interpreter start.
    monkeypatch.setattr(sys, "argv", ["rl_zoo3.train", *_zoo_args(config, env_id, tmp_path)])
    train()
    tags = _tensorboard_tags(tmp_path, env_id)
    for key in ("success", "spl", "sna", "dspl", "dsna", "episode_length", "collisions"):
        assert f"nav/{key}" in tags
    assert "eval/heard/spl" in tags and "eval/unheard/dspl" in tags
    if "_small" in path.stem:  # the cpu recipe cloned the oracle first: in cloning epochs, in event files of its own
        cloning = _tensorboard_tags(tmp_path, env_id, "cloning")
        assert "cloning/agreement" in cloning and "cloning/behaviour_success" in cloning
        assert not [tag for tag in tags if tag.startswith("cloning/")]
    assert (tmp_path / "logs" / "ppo_lstm" / f"{env_id}_1" / f"{env_id}.zip").is_file()


@pytest.mark.slow
def test_the_documented_commands_train_enjoy_and_record(tmp_path):
    """The README's commands as a user types them: train, enjoy, then a video."""
    config = _tiny_copy(REPO / "zoo_configs" / "davnav_small.yml", tmp_path)
    env_id = "DAVNav-Small-Dynamic-v0"
    # The README's way of naming a class of the package in policy_kwargs.
    content = yaml.safe_load(config.read_text())
    content[env_id]["policy_kwargs"] = (
        "dict(profile='small', features_extractor_class=importlib.import_module('sb3_davnav.policies').DAVNavExtractor)"
    )
    config.write_text(yaml.safe_dump(content))

    def run(*argv):
        return subprocess.run([sys.executable, *argv], cwd=tmp_path, capture_output=True, text=True, timeout=300)

    done = run("-m", "rl_zoo3.train", *_zoo_args(config, env_id, tmp_path))
    assert done.returncode == 0, done.stderr[-2000:]
    assert "nav/spl" in _tensorboard_tags(tmp_path, env_id)
    done = run("-m", "rl_zoo3.enjoy", "--algo", "ppo_lstm", "--env", env_id, "--gym-packages", "sb3_davnav",
               "-f", str(tmp_path / "logs"), "--exp-id", "1", "--no-render", "-n", "20", "--deterministic")
    assert done.returncode == 0, done.stderr[-2000:]
    assert "Episode Length" in done.stdout
    model = tmp_path / "logs" / "ppo_lstm" / f"{env_id}_1" / f"{env_id}.zip"
    # rl-zoo pickles the policy_kwargs, with the extractor class in them: a file to trust.
    done = run("-m", "sb3_davnav", "record", str(model), "--trust-model-file", "--episodes", "1",
               "-o", str(tmp_path / "zoo.gif"))
    assert done.returncode == 0, done.stderr[-2000:]
    assert (tmp_path / "zoo.gif").stat().st_size > 0


@pytest.mark.slow
def test_rl_zoo_s_own_evaluation_runs_on_the_registered_ids(tmp_path, monkeypatch):
    """rl-zoo's evaluation env gets none of the file's env_kwargs (rl_zoo3 2.9): with the
    model's id it is still the model's env. The map keeps the id's 64 cells for that; the
    evaluation env gets only a short time limit, so that the test stays small."""
    from rl_zoo3.train import train

    config = _tiny_copy(REPO / "zoo_configs" / "avwan_small.yml", tmp_path)
    content = yaml.safe_load(config.read_text())
    env_id = "AVWaN-Small-Dynamic-v0"
    content[env_id]["env_kwargs"]["map_size"] = 64
    config.write_text(yaml.safe_dump(content))
    argv = _zoo_args(config, env_id, tmp_path)
    argv[argv.index("--eval-freq") + 1] = "16"
    argv += ["--eval-episodes", "1", "--eval-env-kwargs", "max_episode_steps:6"]
    monkeypatch.setattr(sys, "argv", ["rl_zoo3.train", *argv])
    train()
    run = tmp_path / "logs" / "ppo_lstm" / f"{env_id}_1"
    evaluations = np.load(run / "evaluations.npz")
    assert list(evaluations["timesteps"]) == [16, 32] and evaluations["results"].shape == (2, 1)
    assert (run / "best_model.zip").is_file()


# The README's line: rl-zoo's record_video has no --gym-packages; importing sb3_davnav first
# registers the ids.
RECORD_VIDEO = "import sb3_davnav, runpy; runpy.run_module('rl_zoo3.record_video', run_name='__main__')"


def test_rl_zoo_s_record_video_through_runpy_writes_a_playable_mp4(tmp_path, tiny_zoo_run):
    pytest.importorskip("moviepy")
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    logs = tiny_zoo_run.parent.parent
    done = subprocess.run(
        [sys.executable, "-c", RECORD_VIDEO, "--algo", "ppo_lstm", "--env", "AudioGoal-v0", "-f", str(logs),
         "--exp-id", "2", "-n", "3", "--deterministic", "-o", str(tmp_path)],
        cwd=REPO, capture_output=True, text=True, timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    (video,) = tmp_path.glob("*.mp4")
    probe = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(video)],
                           capture_output=True, text=True).stderr
    stream = next(line for line in probe.splitlines() if "Video:" in line)
    assert "yuv420p" in stream and "736x736" in stream, stream
    assert RECORD_VIDEO in (REPO / "zoo_configs" / "README.md").read_text()


def _with_own_sounds(config: Path, wav_folder: Path) -> Path:
    content = yaml.safe_load(config.read_text())
    for hp in content.values():
        hp["env_kwargs"]["sounds"] = str(wav_folder)
    config.write_text(yaml.safe_dump(content))
    return config


def test_a_zoo_file_names_a_folder_of_own_sounds(tmp_path, wav_folder):
    from sb3_davnav.envs.kinds import Condition
    from sb3_davnav.training.config import train_config_from_zoo

    config = _with_own_sounds(_tiny_copy(REPO / "zoo_configs" / "davnav_small.yml", tmp_path), wav_folder)
    run = train_config_from_zoo(config, "dynamic")
    run.check_env()
    env = run.env.make()
    assert set(env.unwrapped.sound_names) == set(env.unwrapped.bank.names("heard")) and len(env.unwrapped.bank) == 9
    env.reset(seed=0)
    assert env.unwrapped.episode.sound in env.unwrapped.bank.names("heard")
    # Evaluation keeps the folder and takes its unheard (or val) split.
    unheard = run.env.for_condition(Condition("unheard", "clean", "test"))
    assert unheard.kwargs["sounds"] == str(wav_folder) and unheard.kwargs["sound_split"] == "unheard"
    assert set(unheard.make().unwrapped.sound_names) == set(env.unwrapped.bank.names("unheard"))
    assert run.env.to_json()["env_kwargs"]["sounds"] == str(wav_folder)  # the model file keeps it


@pytest.mark.slow
def test_rl_zoo_trains_on_a_folder_of_own_sounds(tmp_path, monkeypatch, wav_folder):
    from rl_zoo3.train import train

    config = _with_own_sounds(_tiny_copy(REPO / "zoo_configs" / "davnav_small.yml", tmp_path), wav_folder)
    monkeypatch.setattr(sys, "argv", ["rl_zoo3.train", *_zoo_args(config, "DAVNav-Small-Dynamic-v0", tmp_path)])
    train()
    assert "eval/unheard/dspl" in _tensorboard_tags(tmp_path, "DAVNav-Small-Dynamic-v0")


def test_the_quick_try_params_line_shrinks_the_cloning(tmp_path, monkeypatch):
    """zoo_configs/README.md's -params override, with fewer decisions still."""
    import re

    from rl_zoo3.train import train

    text = (REPO / "zoo_configs" / "README.md").read_text()
    (override,) = re.findall(r'"(callback:\[.*?\])"', text)
    override = override.replace("decisions=2000, epochs=4", "decisions=20, epochs=1")
    config = _tiny_copy(REPO / "zoo_configs" / "davnav_small.yml", tmp_path)
    env_id = "DAVNav-Small-Dynamic-v0"
    monkeypatch.setattr(sys, "argv", ["rl_zoo3.train", *_zoo_args(config, env_id, tmp_path), "-params", override])
    train()
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    (run,) = glob.glob(str(tmp_path / "tb" / env_id / "RecurrentPPO_*"))
    # The cloning counts epochs, PPO steps: each in event files of its own.
    cloning = EventAccumulator(os.path.join(run, "cloning"))
    cloning.Reload()
    assert [e.value for e in cloning.Scalars("cloning/decisions")] == [20]
    acc = EventAccumulator(run)
    acc.Reload()
    assert not [tag for tag in acc.Tags()["scalars"] if tag.startswith("cloning/")]
    assert acc.PluginTagToContent("hparams")  # HParamsCallback wrote the HParams tab
    from tensorboard.plugins.hparams import plugin_data_pb2

    metrics = set()
    for content in acc.PluginTagToContent("hparams").values():
        data = plugin_data_pb2.HParamsPluginData.FromString(content)
        metrics |= {info.name.tag for info in data.experiment.metric_infos}
    logged = set(acc.Tags()["scalars"])
    assert metrics and metrics <= logged, metrics - logged  # HParams name only figures the run logs
