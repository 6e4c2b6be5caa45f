"""The command line: its own subcommands (scenes, bench), the workflow ones (train,
evaluate, record, quickstart), and its error convention (one line, exit code 2)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from sb3_davnav import cli
from sb3_davnav.algorithms import DAVNavPPO
from sb3_davnav.cli import main
from sb3_davnav.formats.model_files import read_metadata

REPO = Path(__file__).resolve().parent.parent


def test_scenes_lists_families_and_splits(capsys):
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    assert "replica_like" in out and "mp3d_like" in out
    assert "train 9, val 4, test 5" in out and "train 59, val 10, test 12" in out


def test_scenes_show_writes_a_png_of_the_plan(tmp_path, capsys):
    path = tmp_path / "scene.png"
    assert main(["scenes", "--show", "replica_like/val/0", "-o", str(path)]) == 0
    image = np.asarray(Image.open(path))
    assert image.ndim == 3 and image.shape[2] == 3 and image.shape[0] > 100
    assert str(path) in capsys.readouterr().out


def test_bad_input_is_one_line_and_exit_code_2(tmp_path, capsys):
    assert main(["scenes", "--show", "replica_like/train/99"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "[0, 8]" in err
    assert main(["scenes", "--show", "nonsense"]) == 2


def test_python_dash_m_runs_the_cli():
    result = subprocess.run(
        [sys.executable, "-m", "sb3_davnav", "scenes"], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0 and "replica_like" in result.stdout


# ---------------------------------------------------------------------------- command line
def _cli(capsys, *argv):
    code = cli.main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.slow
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


def test_evaluate_takes_an_rl_zoo_run_folder_and_says_which_model(tmp_path, capsys, tiny_zoo_run):
    out = tmp_path / "ev"
    code, _, err = _cli(capsys, "evaluate", str(tiny_zoo_run), "--episodes", "1", "--splits", "heard",
                        "--workers", "1", "-o", str(out))
    assert code == 0, err
    assert "using AudioGoal-v0.zip, the final model, as rl-zoo's enjoy loads by default" in err
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert len(rows) == 1 and rows[0]["agent"].endswith("AudioGoal-v0.zip")
    # --load-best, and logs/ALGO/ENV_ID for the latest run (rl-zoo's --exp-id 0)
    code, _, err = _cli(capsys, "evaluate", str(tiny_zoo_run.parent / "AudioGoal-v0"), "--load-best",
                        "--episodes", "1", "--splits", "heard", "--workers", "1", "-o", str(out))
    assert code == 0 and "the latest run of" in err and "using best_model.zip" in err
    code, _, err = _cli(capsys, "evaluate", str(tmp_path), "--episodes", "1")
    assert code == 2 and "is a folder without a model" in err and "does not exist" not in err


@pytest.mark.slow
def test_train_from_flags_and_from_a_zoo_file_then_resume(tmp_path, capsys):
    run = tmp_path / "avnav"
    tiny = ["--timesteps", "150", "--n-envs", "1", "--vec-env", "dummy", "--eval-freq", "0", "--final-episodes", "0"]
    code, stdout, _ = _cli(capsys, "train", "--model", "avnav", "--task", "static", "--max-episode-steps", "6",
                           "--recipe", "thesis", *tiny, "--log-dir", str(run))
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
    # The small zoo file (the cpu recipe) with its cloning of the oracle cut to 30 decisions.
    small = (REPO / "zoo_configs" / "avnav_small.yml").read_text().replace("decisions: 20000", "decisions: 30")
    config = _write(tmp_path / "avnav_small.yml", small.replace("epochs: 12", "epochs: 1"))
    code, _, _ = _cli(capsys, "train", "--config", str(config), "--task", "static", *tiny, "--eval-episodes", "1",
                      "--log-dir", str(zoo))
    assert code == 0
    saved = json.loads((zoo / "run.json").read_text())
    assert saved["policy"] == "sb3_davnav.policies.AVNavPolicy" and saved["hyperparams"]["clip_range"] == 0.1
    assert saved["cloning"] == {"decisions": 30, "epochs": 1, "eval_every": 4}
    assert (zoo / "cloned.zip").is_file() and json.loads((zoo / "cloning.json").read_text())["decisions"] == 30
    assert DAVNavPPO.load(zoo / "final.zip").policy.profile == "small"


@pytest.mark.slow
def test_quickstart_runs_end_to_end(tmp_path, capsys):
    code, stdout, _ = _cli(capsys, "quickstart", "--decisions", "40", "--epochs", "2", "--timesteps", "150",
                           "--n-envs", "1", "--episodes", "1", "--eval-episodes", "1", "--workers", "1",
                           "--log-dir", str(tmp_path / "qs"))
    assert code == 0
    cloned = json.loads((tmp_path / "qs" / "cloning.json").read_text())
    assert cloned["decisions"] == 40 and [p["epoch"] for p in cloned["validation_curve"]] == [2]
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
        "bad_kwargs": str(_write(tmp_path / "kw.yml", zoo.replace("dict(profile='small',", "dict(profile=small,"))),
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
    (["train", "--config", "{bad_kwargs}"], "policy_kwargs holds 'small', which is not a literal"),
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


@pytest.mark.slow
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


def test_options_take_their_defaults_from_the_config_dataclasses_and_a_given_zero_counts(capsys):
    from sb3_davnav.cli import _RUN_FLAGS, _given, build_parser
    from sb3_davnav.training.config import TrainConfig

    args = build_parser().parse_args(["train", "--final-episodes", "0", "--eval-freq", "0", "--timesteps", "5"])
    assert _given(args, _RUN_FLAGS) == {"timesteps": 5, "eval_freq": 0, "final_episodes": 0}
    assert _given(build_parser().parse_args(["train"]), _RUN_FLAGS) == {}  # the dataclass fills the rest
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"processes of the final evaluation; 0: one per core (default {TrainConfig.workers})" in text
    assert "parallel envs (default the recipe's: cpu 4, thesis 5)" in text  # the recipe decides these
    assert "(default the recipe's: cpu 0, thesis 7,500,000)" in text


def test_outputs_that_cannot_be_written_are_refused_before_the_work_with_exit_code_2(capsys):
    for argv in (
        ["record", "random", "-o", "/proc/x.mp4"],
        ["evaluate", "random", "--episodes", "1", "-o", "/proc/results"],
        ["scenes", "--show", "replica_like/val/0", "-o", "/proc/x.png"],
    ):
        assert main(argv) == 2
        out = capsys.readouterr()
        assert out.err.strip().count("\n") == 0 and "/proc/" in out.err and "cannot be written" in out.err
        assert "wrote" not in out.out and "results:" not in out.out


def test_a_failed_video_write_is_an_error_and_leaves_no_file(tmp_path, monkeypatch):
    from PIL import Image

    from sb3_davnav.common.errors import InputError
    from sb3_davnav.common.files import partial_files
    from sb3_davnav.evaluation.evaluate import AgentSpec, Condition, env_config_for
    from sb3_davnav.evaluation.videos import record_episodes

    def disk_full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Image.Image, "save", disk_full)
    spec = AgentSpec("random", env_config_for("davnav", map_size=32, max_episode_steps=2))
    with pytest.raises(InputError, match=r"writing .*episodes\.gif failed \(OSError: .*No space left"):
        record_episodes(spec, Condition(), 1, tmp_path / "episodes.gif", progress=False)
    assert list(tmp_path.iterdir()) == [] and partial_files(tmp_path) == []


def test_train_sounds_flag_names_a_folder_of_own_wav_files(wav_folder, capsys):
    from sb3_davnav.cli import _train_config_from_args, build_parser

    args = build_parser().parse_args(["train", "--sounds", str(wav_folder), "--timesteps", "0"])
    config = _train_config_from_args(args)
    assert config.env.kwargs["sounds"] == str(wav_folder)
    config.check_env()
    assert config.env.make().unwrapped.bank.description == f"folder {wav_folder}"
    code, _, err = _cli(capsys, "train", "--sounds", str(wav_folder / "nope"), "--timesteps", "0",
                        "--log-dir", str(wav_folder.parent / "never"))
    assert code == 2 and "a folder of wav files or a SoundBank" in err and "(no such folder)" in err


def test_train_clone_flags_set_the_recipes_cloning_dagger_rounds_included(capsys):
    from sb3_davnav.cli import _train_config_from_args, build_parser

    args = build_parser().parse_args(["train", "--clone-decisions", "80000", "--clone-rounds", "2",
                                      "--clone-learner-horizon", "40"])
    cloning = _train_config_from_args(args).cloning
    assert (cloning["decisions"], cloning["rounds"], cloning["learner_horizon"]) == (80000, 2, 40)
    assert cloning["epochs"] == 12 and cloning["oracle_share"] == 0.5  # the recipe's others stay
    code, _, err = _cli(capsys, "train", "--clone-rounds", "0", "--timesteps", "0")
    assert code == 2 and "rounds" in err


def test_record_picks_episodes_by_id_and_by_outcome(tmp_path, capsys):
    from sb3_davnav.common.errors import InputError
    from sb3_davnav.evaluation.evaluate import AgentSpec, Condition, env_config_for
    from sb3_davnav.evaluation.videos import record_episodes

    short = env_config_for("davnav", map_size=32, max_episode_steps=2)  # random fails in two decisions
    _, records = record_episodes(AgentSpec("random", short), Condition(), 2, tmp_path / "a.gif", progress=False,
                                 episode_ids=[7, 3])
    assert [r["episode_id"] for r in records] == [7, 3]
    _, records = record_episodes(AgentSpec("random", short), Condition(), 2, tmp_path / "b.gif", progress=False,
                                 outcome="failure")
    assert [r["success"] for r in records] == [0.0, 0.0]
    with pytest.raises(InputError, match="none of the 2 episodes played ended in success"):
        record_episodes(AgentSpec("random", short), Condition(), 1, tmp_path / "c.gif", progress=False,
                        episode_ids=[0, 1], outcome="success")
    with pytest.raises(InputError, match=r"episode ids \[1000\] are not in the 1000-episode test set"):
        record_episodes(AgentSpec("random", short), Condition(), 1, tmp_path / "d.gif", progress=False,
                        episode_ids=[1000])
    code, stdout, _ = _cli(capsys, "record", "oracle", "--like", "davnav", "--episode-ids", "4", "1",
                           "-o", str(tmp_path / "o.gif"))
    assert code == 0 and "2 episodes, 2 successful (episode 4 success, 1 success)" in stdout


def test_init_policy_starts_a_run_without_cloning_and_says_what_it_cannot_take(capsys, tmp_path):
    assert main(["train", "--init-policy", str(tmp_path / "cloned.zip"), "--clone-epochs", "2"]) == 2
    assert "--init-policy starts from a policy without cloning: --clone-epochs cannot" in capsys.readouterr().err
    assert main(["train", "--init-policy", str(tmp_path / "missing.zip"), "--timesteps", "8"]) == 2
    assert "missing.zip" in capsys.readouterr().err
    assert main(["train", "--resume", "--log-dir", str(tmp_path), "--init-policy", "x.zip"]) == 2
    assert "--init-policy cannot change them" in capsys.readouterr().err
