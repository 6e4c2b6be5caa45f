"""Careless and hostile command-line input: every bad value is refused before any work, in one
line with exit code 2, and a refused run leaves nothing behind."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_davnav.cli import main
from sb3_davnav.common.errors import InputError
from sb3_davnav.training.run import resumed_config

REPO = Path(__file__).resolve().parent.parent


def test_a_run_whose_n_steps_the_memory_cannot_hold_is_one_line(tmp_path, tiny_run):
    from sb3_davnav.training.run import run_training

    cfg = tiny_run()
    cfg.hyperparams["n_steps"] = 10**12
    with pytest.raises(InputError, match=r"n_steps=1,000,000,000,000 x n_envs=1 needs a rollout buffer"):
        run_training(cfg, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


def test_counts_the_machine_cannot_hold_are_refused_in_one_line(tmp_path, tiny_run, capsys):
    from sb3_davnav.common.threads import max_processes, set_threads, worker_count
    from sb3_davnav.envs.kinds import Condition, env_config_for
    from sb3_davnav.evaluation.evaluate import AgentSpec
    from sb3_davnav.evaluation.videos import record_episodes

    limit = max_processes()
    with pytest.raises(InputError, match=rf"n_envs must be an integer in \[1, {limit}\], got 10000"):
        tiny_run(n_envs=10_000, vec_env="subproc")
    with pytest.raises(InputError, match=r"n_envs must be an integer in \[1, 256\], got 10000"):
        tiny_run(n_envs=10_000, vec_env="dummy")
    with pytest.raises(InputError, match=rf"workers must be an integer in \[0, {limit}\], got 10000"):
        worker_count(10_000)
    with pytest.raises(InputError, match=r"workers must be an integer in \[0, \d+\], got 10000"):
        tiny_run(workers=10_000)
    with pytest.raises(InputError, match=r"threads must be an integer in \[1, \d+\], got 100000"):
        set_threads(100_000)
    spec = AgentSpec("random", env_config_for("davnav", map_size=32, max_episode_steps=2))
    with pytest.raises(InputError, match=r"fps must be a finite number in \(0.0, 100.0\], got 1000000000.0"):
        record_episodes(spec, Condition(), 1, tmp_path / "x.gif", fps=1e9, progress=False)
    assert not (tmp_path / "x.gif").exists()
    for argv, message in (
        (["evaluate", "random", "--workers", "10000", "-o", str(tmp_path / "e")], "workers must be an integer in"),
        (["evaluate", "random", "--threads", "100000", "-o", str(tmp_path / "e")], "threads must be an integer in"),
        (["record", "random", "--fps", "1e9", "-o", str(tmp_path / "x.gif")], "fps must be a finite number in"),
        (["train", "--n-envs", "10000", "--log-dir", str(tmp_path / "r")], "n_envs must be an integer in [1, "),
    ):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and message in err, err


def _one_line(capsys, argv: list[str], message: str) -> None:
    assert main(argv) == 2, argv
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith(f"sb3-davnav {argv[0]}: error: ") and message in err, err


def test_a_log_dir_that_cannot_be_written_is_refused_before_the_setup(tmp_path, tiny_run, capsys):
    import time

    from sb3_davnav.training.run import run_training

    a_file = tmp_path / "file"
    a_file.write_text("x")
    started = time.perf_counter()
    for log_dir, message in ((a_file, "is a file; give a folder"), (Path("/proc/run"), "cannot be written")):
        _one_line(capsys, ["train", "--log-dir", str(log_dir), "--n-envs", "1", "--vec-env", "dummy"], message)
        with pytest.raises(InputError, match="log_dir .*" + message.split(";")[0]):
            run_training(tiny_run(), log_dir, progress=False)
    assert time.perf_counter() - started < 20  # no env was built first (about 8 s before)


def test_negative_seeds_are_one_line(tmp_path, tiny_run, capsys):
    with pytest.raises(InputError, match=r"seed must be an integer in \[0, 4294967295\], got -1"):
        tiny_run(seed=-1)
    _one_line(capsys, ["train", "--seed", "-1", "--log-dir", str(tmp_path / "r")], "seed must be an integer in [0, ")
    _one_line(capsys, ["evaluate", "random", "--seed", "-1", "--episodes", "1", "-o", str(tmp_path / "e")],
              "--seed must be an integer in [0, 4294967295], got -1")
    _one_line(capsys, ["soak", "--seed", "-1", "--steps", "1"], "--seed must be an integer in [0, 4294967295], got -1")


def _cli_process(*argv: str) -> tuple[int, str]:
    """The command line in its own process (optuna's log handler keeps the stderr it found
    when first imported), from this checkout."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "sb3_davnav", *argv], cwd=REPO, capture_output=True, text=True,
                          timeout=300)
    return done.returncode, done.stderr.strip()


def test_tune_storage_that_cannot_be_opened_is_one_line_and_leaves_no_tune_json(tmp_path):
    for storage in ("nosuchdialect://x/y", "sqlite:////proc/nope/optuna.db"):
        log_dir = tmp_path / "tune"
        code, err = _cli_process("tune", "--storage", storage, "--log-dir", str(log_dir), "--trials", "1")
        assert code == 2 and err.count("\n") == 0 and "cannot be opened" in err, err
        assert not (log_dir / "tune.json").exists()


def test_tune_prints_a_trial_s_user_error_once_without_optuna_s_traceback(tmp_path):
    if th.cuda.is_available():
        pytest.skip("needs a machine without CUDA (the trial's error is --device cuda)")
    code, err = _cli_process("tune", "--device", "cuda", "--log-dir", str(tmp_path / "t"), "--trials", "1",
                             "--n-envs", "1", "--timesteps", "16", "--evaluations", "1", "--eval-episodes", "1")
    assert code == 2 and "Traceback" not in err and "Trial 0 failed" not in err, err
    assert err.splitlines()[-1].startswith("sb3-davnav tune: error: ") and "CUDA device" in err, err


def test_scenes_show_with_a_digit_that_is_not_ascii_is_one_line(capsys):
    _one_line(capsys, ["scenes", "--show", "replica_like/val/\u00b2"], "--show takes FAMILY/SPLIT/INDEX")


def test_an_output_name_longer_than_the_file_system_allows_is_refused_first(tmp_path, capsys):
    out = tmp_path / ("a" * 300 + ".gif")
    _one_line(capsys, ["record", "random", "-o", str(out)], "more than the 255 the file system allows")
    _one_line(capsys, ["evaluate", "random", "--episodes", "1", "-o", str(tmp_path / ("b" * 300))],
              "more than the 255 the file system allows")


def test_an_rl_zoo_run_config_that_is_a_yaml_list_is_named(tmp_path):
    from sb3_davnav.common.errors import ModelFileError
    from sb3_davnav.formats.zoo import read_run_config

    (tmp_path / "DAVNav-Dynamic-v0").mkdir()
    (tmp_path / "DAVNav-Dynamic-v0" / "config.yml").write_text("- policy\n- env_kwargs\n")
    with pytest.raises(ModelFileError, match=r"config\.yml: rl-zoo's config must be a mapping .* got list"):
        read_run_config(tmp_path / "DAVNav-Dynamic-v0.zip")


def test_a_checkpoint_whose_n_envs_differs_from_run_json_is_one_line(tmp_path, tiny_model):
    import shutil

    from sb3_davnav.training.run import run_training

    folder = tmp_path / "run"
    shutil.copytree(tiny_model.parent, folder)
    data = json.loads((folder / "run.json").read_text())
    data["n_envs"] = 2
    (folder / "run.json").write_text(json.dumps(data))
    with pytest.raises(InputError, match=r"final\.zip was saved with n_envs=1, but .*run\.json has n_envs=2"):
        run_training(resumed_config(folder, timesteps=10**6), folder, resume=True, progress=False)


def test_what_would_be_ignored_is_refused_naming_the_field(capsys):
    import gymnasium as gym

    from sb3_davnav.common.errors import InputTypeError
    from sb3_davnav.common.threads import worker_count

    if not th.cuda.is_available():
        from sb3_davnav.common.validation import check_device

        with pytest.raises(InputError, match=r"device 'cuda': torch sees 0 CUDA device\(s\) here; use auto or cpu"):
            check_device("device", "cuda")
        _one_line(capsys, ["evaluate", "random", "--device", "cuda", "--episodes", "1"], "CUDA device")
    with pytest.raises(InputError, match=r"workers must be an integer in \[0, \d+\], got -1"):
        worker_count(-1)
    _one_line(capsys, ["evaluate", "random", "--workers", "-1", "--episodes", "1"], "workers must be an integer in")
    with pytest.raises(InputError, match=r"map_size=64 needs maps including 'geometric'"):
        gym.make("AudioGoal-v0", map_size=64)
    with pytest.raises(InputError, match=r"acoustic_map_size=8 needs maps including 'acoustic'"):
        gym.make("AudioGoal-v0", maps=["geometric"], acoustic_map_size=8)
    with pytest.raises(InputError, match=r"waypoint_grid=5 needs action_space='waypoints' \(got action_space='raw'"):
        gym.make("AudioGoal-v0", waypoint_grid=5)
    with pytest.raises(InputTypeError, match=r"episode_seed must be an integer in \[0, 4294967295\], got 1.5"):
        gym.make("AudioGoal-v0", episode_seed=1.5)
    with pytest.raises(InputTypeError, match=r"episode_seed must be an integer .*, got '3'"):
        gym.make("AudioGoal-v0", episode_seed="3")
    assert gym.make("DAVNav-Small-Dynamic-v0").observation_space["geometric_map"].shape[0] == 64  # ids still build


def test_a_time_limit_that_is_not_positive_is_refused_before_training(tmp_path, capsys):
    from sb3_davnav.envs.kinds import EnvConfig

    with pytest.raises(InputError, match=r"max_episode_steps must be an integer >= 1, got -1"):
        EnvConfig("DAVNav-Dynamic-v0", {"max_episode_steps": -1})
    _one_line(capsys, ["train", "--max-episode-steps", "0", "--log-dir", str(tmp_path / "r"), "--n-envs", "1",
                       "--vec-env", "dummy"], "max_episode_steps must be an integer >= 1, got 0")
    assert not (tmp_path / "r").exists()


def test_a_plan_file_that_is_not_utf8_is_one_line(tmp_path, capsys):
    plan = tmp_path / "plan.yml"
    plan.write_bytes(b"runs:\n  a: {model: davnav}\n# \xff\xfe not utf-8\n")
    assert main(["bench", "learning", "--config", str(plan), "--report-only"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "plan.yml" in err[0] and "cannot be read" in err[0]


def test_evaluate_from_python_refuses_more_workers_than_the_machine_can_hold():
    from sb3_davnav.common.threads import max_processes
    from sb3_davnav.evaluation.evaluate import evaluate

    with pytest.raises(InputError, match="workers"):
        evaluate([], [], workers=max_processes() + 1)


# ---------------------------------------------------------------------------- refused before any work
def test_evaluations_without_episodes_are_refused_before_the_cloning(tmp_path, wav_folder, capsys):
    import time

    log_dir = tmp_path / "run"
    started = time.perf_counter()
    _one_line(capsys, ["train", "--sounds", str(wav_folder), "--eval-episodes", "0", "--log-dir", str(log_dir)],
              "eval_episodes=0 with eval_freq=50000: the evaluations during training need eval_episodes >= 1")
    assert time.perf_counter() - started < 20 and not log_dir.exists()  # no cloning first (minutes before)
    # Without evaluations during training (eval_freq 0) no episodes are needed.
    from sb3_davnav.training.config import train_config

    assert train_config(eval_freq=0, eval_episodes=0).eval_episodes == 0


class FailsInPPO(BaseCallback):
    """A callback that fails in the first PPO step: a run that did work, then failed."""

    def _on_step(self) -> bool:
        raise RuntimeError("failed in PPO")


def test_a_run_that_fails_before_its_first_checkpoint_leaves_nothing_to_block_its_rerun(tmp_path, tiny_run):
    from sb3_davnav.training.run import run_training

    cfg = tiny_run(timesteps=32, cloning={"decisions": 16, "epochs": 1}, callbacks=["test_cli_inputs.FailsInPPO"])
    for log_dir, kept in ((tmp_path / "new", []), (tmp_path / "given", ["notes.txt"])):
        for name in kept:  # a folder the user made: what was there stays
            log_dir.mkdir()
            (log_dir / name).write_text("mine")
        with pytest.raises(RuntimeError, match="failed in PPO"):
            run_training(cfg, log_dir, progress=False, baselines=False, trust_model_file=True)
        # run.json, cloned.zip and the logs are gone: `train --log-dir` of the corrected run is not refused.
        assert sorted(p.name for p in log_dir.iterdir()) == kept if kept else not log_dir.exists()


@pytest.mark.parametrize(("flags", "message"), [
    (["--profile", "bogus"], "profile must be one of ['full', 'small'], got 'bogus'"),
    (["--map-size", "3"], "map_size (cells of 0.1 m) must be an integer in [8, 512], got 3"),
    (["--init-policy", "/no/such/model.zip"], "model file '/no/such/model.zip' does not exist"),
])
def test_tune_with_a_bad_setting_is_one_line_and_leaves_no_folder(tmp_path, flags, message):
    log_dir = tmp_path / "tune"
    code, err = _cli_process("tune", *flags, "--log-dir", str(log_dir), "--trials", "1")
    assert code == 2 and err.count("\n") == 0 and message in err, err
    assert not log_dir.exists()  # no optuna.db, tune.json or lock file of a sweep that never started


def test_a_benchmark_report_that_cannot_be_written_is_refused_before_the_runs(tmp_path, capsys):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    for output, message in ((a_file / "results.md", "is not a folder"), (Path("/proc/nope/results.md"),
                                                                           "cannot be written")):
        for extra in (["--report-only"], ["--runs", "no-such-run"]):
            assert main(["bench", "learning", *extra, "--output", str(output)]) == 2
            err = capsys.readouterr().err.strip()
            assert err.count("\n") == 0 and "--output" in err and message in err, err
    argv = ["bench", "learning", "--runs", "x", "--log-root", str(a_file), "--output", str(tmp_path / "r.md")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--log-root" in err and "is a file; give a folder" in err, err
