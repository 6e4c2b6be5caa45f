"""Hostile and careless input (issue 23): a run folder is plain data like a model file,
reads and counts are bounded, and user errors are one line with exit code 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch as th
import yaml
from stable_baselines3.common.callbacks import BaseCallback

from sb3_davnav.cli import main
from sb3_davnav.common.errors import InputError
from sb3_davnav.formats.zoo import parse_zoo_value, resolve_policy_kwargs
from sb3_davnav.training.config import TrainConfig, train_config_from_zoo
from sb3_davnav.training.run import resumed_config

REPO = Path(__file__).resolve().parent.parent


class Marker(BaseCallback):
    """A callback of no allow-listed package: a run folder naming it needs trust."""

    def _on_step(self) -> bool:
        return True


def _policy_kwargs_strings() -> list[str]:
    """Every policy_kwargs string of the shipped zoo files and the ablation files."""
    found = set()
    for path in [*(REPO / "zoo_configs").glob("*.yml"), *(REPO / "docs" / "ablations").glob("*.yml")]:
        for entry in (yaml.safe_load(path.read_text()) or {}).values():
            if isinstance(entry, dict) and isinstance(entry.get("policy_kwargs"), str):
                found.add(entry["policy_kwargs"])
    return sorted(found)


# ---------------------------------------------------------------------------- 23.1, 20.7
def test_every_shipped_policy_kwargs_string_is_read_without_eval_as_eval_would():
    strings = _policy_kwargs_strings()
    assert len(strings) >= 5
    for text in strings:
        assert parse_zoo_value(text, "test") == eval(text, {})  # noqa: S307 - the shipped, literal strings
    # The forms with classes rl-zoo's users write: kept as dotted names, resolved on use.
    text = (
        "dict(net_arch=[64, dict(pi=[64], vf=[-1, 1e-3])], activation_fn=nn.ReLU, optimizer_class=th.optim.Adam, "
        "features_extractor_class=importlib.import_module('sb3_davnav.policies').DAVNavExtractor, "
        "features_extractor_kwargs=dict(activation_fn=th.nn.Tanh))"
    )
    parsed = parse_zoo_value(text, "test")
    assert parsed["activation_fn"] == "torch.nn.ReLU" and parsed["optimizer_class"] == "torch.optim.Adam"
    assert parsed["features_extractor_class"] == "sb3_davnav.policies.DAVNavExtractor"
    assert json.loads(json.dumps(parsed)) == parsed
    from sb3_davnav.policies import DAVNavExtractor

    resolved = resolve_policy_kwargs(parsed, "test")
    assert resolved["activation_fn"] is th.nn.ReLU and resolved["optimizer_class"] is th.optim.Adam
    assert resolved["features_extractor_class"] is DAVNavExtractor
    assert resolved["features_extractor_kwargs"]["activation_fn"] is th.nn.Tanh


@pytest.mark.parametrize("text", [
    "__import__('os').system('touch {marker}')",
    "dict(a=open('{marker}', 'w'))",
    "dict(activation_fn=importlib.import_module('os').system)",
    "dict(activation_fn=sys.modules)",
    "[0] * 10 ** 10",
    "dict(activation_fn=sb3_davnav.__main__.X)",
])
def test_a_policy_kwargs_string_that_is_not_plain_data_is_refused_and_runs_nothing(tmp_path, text):
    marker = tmp_path / "ran"
    with pytest.raises(InputError, match="not a literal, dict.*--trust-model-file"):
        parse_zoo_value(text.format(marker=marker), "config x.yml")
    assert not marker.exists()


def _run_folder(tmp_path: Path, tiny_run, change) -> Path:
    """A run folder whose run.json is a tiny run's, changed by ``change(data)``."""
    data = tiny_run().to_json()
    change(data)
    folder = tmp_path / "run"
    folder.mkdir(parents=True)
    (folder / "run.json").write_text(json.dumps(data))
    return folder


HOSTILE_RUNS = {
    "policy_kwargs string": lambda d: d.update(policy_kwargs="__import__('os').system('touch MARKER')"),
    "callback": lambda d: d.update(callbacks=[{"subprocess.Popen": {"args": ["touch", "MARKER"]}}]),
    "bare callback name": lambda d: d.update(callbacks=["os.system"]),
    "env_wrapper": lambda d: d.update(env_wrapper={"subprocess.Popen": {"args": ["touch", "MARKER"]}}),
    "policy": lambda d: d.update(policy="subprocess.Popen"),
    "policy_kwargs class": lambda d: d["policy_kwargs"].update(activation_fn="subprocess.Popen"),
    "env id": lambda d: d["env"].update(env_id="evil_module:Env"),
    "a private path": lambda d: d.update(callbacks=["sb3_davnav.__main__.X"]),
}


@pytest.mark.parametrize("name", list(HOSTILE_RUNS))
def test_resume_refuses_a_run_folder_that_names_code_in_one_line(tmp_path, tiny_run, name, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    folder = _run_folder(tmp_path, tiny_run, HOSTILE_RUNS[name])
    with pytest.raises(InputError, match="--trust-model-file") as refused:
        resumed_config(folder)
    assert "run.json" in str(refused.value)
    assert main(["train", "--resume", "--log-dir", str(folder)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--trust-model-file" in err, err
    assert not (tmp_path / "MARKER").exists() and sorted(p.name for p in folder.iterdir()) == ["run.json"]


def test_a_trusted_run_folder_may_name_other_classes(tmp_path, tiny_run):
    folder = _run_folder(tmp_path, tiny_run, lambda d: d.update(callbacks=["test_hardening.Marker"]))
    with pytest.raises(InputError, match="'test_hardening.Marker' is not a stable_baselines3.*--trust-model-file"):
        resumed_config(folder)
    cfg = resumed_config(folder, trust=True)
    assert cfg.resolve(trust=True).callbacks == [(Marker, {})]
    # Trust lifts the package limit, not the kind: a callback must still be a callback.
    folder = _run_folder(tmp_path / "b", tiny_run, lambda d: d.update(callbacks=["subprocess.Popen"]))
    with pytest.raises(InputError, match="is not a stable_baselines3.common.callbacks.BaseCallback subclass"):
        resumed_config(folder, trust=True)


def test_a_zoo_run_keeps_plain_data_that_resumes_to_the_same_config():
    cfg = train_config_from_zoo(REPO / "zoo_configs" / "davnav_small.yml", "dynamic", n_envs=1)
    assert cfg.policy_kwargs["features_extractor_kwargs"]["audio_encoder"] == "spectrum"
    data = json.loads(json.dumps(cfg.to_json()))  # what run.json holds
    assert data["policy_kwargs"] == cfg.policy_kwargs and isinstance(data["policy_kwargs"], dict)
    assert TrainConfig.from_json(data).to_json() == cfg.to_json()
    # A class given from Python is stored by its dotted name and resolved back.
    import dataclasses

    tanh = dataclasses.replace(cfg, policy_kwargs={**cfg.policy_kwargs, "activation_fn": th.nn.Tanh})
    assert tanh.policy_kwargs["activation_fn"] == "torch.nn.modules.activation.Tanh"
    assert tanh.resolve().policy_kwargs["activation_fn"] is th.nn.Tanh
    # An old run.json holding rl-zoo's string still resumes, parsed without eval.
    data["policy_kwargs"] = "dict(profile='small', ortho_init=False)"
    assert TrainConfig.from_json(data).policy_kwargs == {"profile": "small", "ortho_init": False}


def test_a_zoo_file_naming_code_is_refused_unless_trusted(tmp_path, capsys):
    content = yaml.safe_load((REPO / "zoo_configs" / "davnav_small.yml").read_text())
    entry = content["DAVNav-Small-Dynamic-v0"]
    entry["callback"].insert(0, {"test_hardening.Marker": {}})
    config = tmp_path / "zoo.yml"
    config.write_text(yaml.safe_dump(content))
    with pytest.raises(InputError, match="callback 'test_hardening.Marker' is not .*--trust-model-file"):
        train_config_from_zoo(config, "dynamic")
    assert train_config_from_zoo(config, "dynamic", trust=True).callbacks == [{"test_hardening.Marker": {}}]
    entry["policy_kwargs"] = "dict(profile=__import__('os').getcwd())"
    config.write_text(yaml.safe_dump(content))
    assert main(["train", "--config", str(config), "--log-dir", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "policy_kwargs holds" in err and "--trust-model-file" in err


# ---------------------------------------------------------------------------- 23.2: bounded reads
def _rewrite_zip(source: Path, target: Path, replace: dict[str, bytes], compress: bool = False) -> Path:
    """A copy of a model zip with the entries of ``replace`` swapped (deflated with ``compress``)."""
    import zipfile

    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for info in old.infolist():
            data = replace.get(info.filename, old.read(info.filename))
            new.writestr(info.filename, data, zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED)
    return target


def _model_data(path: Path) -> dict:
    import zipfile

    with zipfile.ZipFile(path) as archive:
        return json.loads(archive.read("data"))


def test_a_model_zip_whose_entry_inflates_past_the_cap_is_refused_unread(tmp_path, tiny_model):
    import tracemalloc

    from sb3_davnav.formats.model_files import MAX_JSON_ENTRY_BYTES, load_model, read_metadata

    bomb = b" " * (MAX_JSON_ENTRY_BYTES + 1024)  # 64 MiB of JSON whitespace deflate to about 64 kB
    path = _rewrite_zip(tiny_model, tmp_path / "bomb.zip", {"data": bomb}, compress=True)
    del bomb
    assert path.stat().st_size < 4 * 1024**2  # a few MB on disk
    tracemalloc.start()
    try:
        for read in (load_model, read_metadata):
            with pytest.raises(InputError, match=rf"bomb\.zip is refused unread: its 'data' entry declares "
                                                 rf"67,109,888 bytes \(at most {MAX_JSON_ENTRY_BYTES:,}\)"):
                read(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 16 * 1024**2, peak


def test_a_model_file_whose_policy_kwargs_build_gigabytes_is_refused_before_building(tmp_path, tiny_model):
    from sb3_davnav.formats.model_files import load_model

    data = _model_data(tiny_model)
    assert isinstance(data["policy_kwargs"], dict)  # plain JSON: SB3 builds what it says
    data["policy_kwargs"]["hidden_size"] = 1_000_000
    path = _rewrite_zip(tiny_model, tmp_path / "wide.zip", {"data": json.dumps(data).encode()})
    with pytest.raises(InputError, match=r"wide\.zip: its policy_kwargs build a network of [\d,]+ bytes, but its "
                                         r"policy\.pth holds [\d,]+"):
        load_model(path)


def test_a_model_file_whose_n_steps_the_memory_cannot_hold_is_refused_for_training(tmp_path, tiny_model):
    from sb3_davnav.formats.model_files import load_model

    data = _model_data(tiny_model)
    data["n_steps"] = 10**12
    path = _rewrite_zip(tiny_model, tmp_path / "long.zip", {"data": json.dumps(data).encode()})
    with pytest.raises(InputError, match=r"long\.zip: n_steps=1,000,000,000,000 x n_envs=1 needs a rollout buffer "
                                         r"of [\d,]+ bytes, more than the [\d,]+ bytes of memory available"):
        load_model(path, for_training=True, hyperparams={})


def test_a_run_whose_n_steps_the_memory_cannot_hold_is_one_line(tmp_path, tiny_run):
    from sb3_davnav.training.run import run_training

    cfg = tiny_run()
    cfg.hyperparams["n_steps"] = 10**12
    with pytest.raises(InputError, match=r"n_steps=1,000,000,000,000 x n_envs=1 needs a rollout buffer"):
        run_training(cfg, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(("payload", "match"), [
    # 105 bytes: an array of one item of a 1 GiB sub-array dtype.
    (b"\x80\x02cnumpy._core.multiarray\n_reconstruct\n(cnumpy\nndarray\n(J\x01\x00\x00\x00tcnumpy\ndtype\n"
     b"((X\x02\x00\x00\x00u1(L1073741824L\ntttRtR.", r"_reconstruct of shape \(1,\) and dtype .*sub-array"),
    # 117 bytes: an object array of 2**30 items given an empty list (numpy itself crashes on it).
    (b"\x80\x02cnumpy._core.multiarray\n_reconstruct\n(cnumpy\nndarray\n(J\x00\x00\x00\x00tC\x01btR"
     b"(J\x01\x00\x00\x00(L1073741824L\ntcnumpy\ndtype\n(X\x01\x00\x00\x00O\x89\x88tR\x89]tb.",
     r"object array state of shape \(1073741824,\) whose list does not hold 1,073,741,824 items"),
    # A raw-data array whose shape declares more than its bytes.
    (b"\x80\x02cnumpy._core.multiarray\n_reconstruct\n(cnumpy\nndarray\n(J\x00\x00\x00\x00tC\x01btR"
     b"(J\x01\x00\x00\x00(L1073741824L\ntcnumpy\ndtype\n(X\x02\x00\x00\x00f8\x89\x88tR\x89C\x00tb.",
     r"array state of shape \(1073741824,\) and dtype float64 \(8,589,934,592 bytes\) from 0 bytes"),
])
def test_a_small_pickle_cannot_make_a_large_array(tmp_path, payload, match):
    from sb3_davnav.safety.unpickler import load_pickle_restricted

    path = tmp_path / "graph.pkl"
    path.write_bytes(payload)
    with pytest.raises(InputError, match=r"graph\.pkl: refusing to unpickle: it calls numpy " + match):
        load_pickle_restricted(path)


def test_numpy_s_own_pickles_still_load(tmp_path):
    import pickle

    import numpy as np

    from sb3_davnav.safety.unpickler import load_pickle_restricted

    data = {"objects": np.array([1, "a", None], dtype=object), "empty": np.zeros((0, 3)),
            "record": np.zeros(2, dtype=[("x", "f4"), ("y", "i8", (2,))]), "scalar": np.int16(-3),
            "big": np.arange(100_000, dtype=np.float32).reshape(100, 1000), "fortran": np.asfortranarray(np.eye(3))}
    for protocol in (2, 4, 5):
        (tmp_path / "a.pkl").write_bytes(pickle.dumps(data, protocol=protocol))
        loaded = load_pickle_restricted(tmp_path / "a.pkl")
        for key, value in data.items():
            assert np.array_equal(loaded[key], value) and loaded[key].dtype == value.dtype, (protocol, key)


def test_an_episode_file_that_decompresses_past_the_cap_is_refused_naming_it(tmp_path, monkeypatch):
    import gzip

    from sb3_davnav.common import files
    from sb3_davnav.datasets.episodes import load_episodes

    path = tmp_path / "episodes.json.gz"
    path.write_bytes(gzip.compress(json.dumps({"episodes": [], "pad": " " * 3_000_000}).encode()))
    monkeypatch.setattr(files, "MAX_GZIP_BYTES", 1_000_000)
    with pytest.raises(InputError, match=r"episodes\.json\.gz decompresses to more than 1,000,000 bytes"):
        load_episodes(path)


def test_a_cache_file_is_not_decompressed_past_its_cap(tmp_path, monkeypatch):
    import tracemalloc

    import numpy as np

    from sb3_davnav.datasets import embedded

    path = tmp_path / "scene.npz"
    np.savez_compressed(path, junk=np.zeros(64 * 1024**2, dtype=np.uint8))  # 64 MiB that deflate to 64 kB
    monkeypatch.setattr(embedded, "MAX_CACHE_BYTES", 32 * 1024**2)
    tracemalloc.start()
    try:
        assert embedded.read_npz_checked(path) is None
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8 * 1024**2, peak


def test_a_long_wav_is_read_for_its_first_second_only(tmp_path):
    import tracemalloc

    import numpy as np
    import scipy.io.wavfile

    from sb3_davnav.world import sounds

    rate = 44_100
    samples = (np.sin(np.arange(rate * 120) / 10.0) * 10_000).astype(np.int16)  # two minutes, 10.6 MB
    scipy.io.wavfile.write(tmp_path / "long.wav", rate, samples)
    del samples
    tracemalloc.start()
    try:
        clip, found = sounds._read_wav(tmp_path / "long.wav", seconds=1.0)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert found == rate and clip.shape == (rate,)
    assert peak < 2 * 1024**2, peak  # a second of float64 samples is 353 kB


# ---------------------------------------------------------------------------- 23.5: caches
def test_another_scene_s_valid_cache_file_is_not_used(scene_cache):
    import shutil

    import numpy as np

    from sb3_davnav.datasets import embedded
    from sb3_davnav.datasets.embedded import load_scene

    ours = load_scene("replica_like", "val", 0)
    other = load_scene("replica_like", "val", 1)
    assert ours.num_nodes != other.num_nodes or not np.array_equal(ours.cells, other.cells)
    shutil.copyfile(embedded._scene_path("replica_like", "val", 1), embedded._scene_path("replica_like", "val", 0))
    embedded._SCENES.clear()
    again = load_scene("replica_like", "val", 0)
    assert np.array_equal(again.cells, ours.cells) and np.array_equal(again.neighbors, ours.neighbors)


@pytest.mark.parametrize("damage", ["neighbour out of range", "one-way edge", "missing array", "moved node"])
def test_a_crafted_cache_file_with_a_recomputed_checksum_is_checked_and_rebuilt(scene_cache, damage):
    import numpy as np

    from sb3_davnav.datasets import embedded
    from sb3_davnav.datasets.embedded import load_scene

    first = load_scene("replica_like", "val", 2)
    path = embedded._scene_path("replica_like", "val", 2)
    with np.load(path) as stored:
        arrays = {k: stored[k] for k in stored.files if k != "checksum"}
    if damage == "neighbour out of range":
        arrays["neighbors"][0, 0] = 10**6
    elif damage == "one-way edge":
        node, heading = np.argwhere(arrays["neighbors"] >= 0)[0]
        arrays["neighbors"][arrays["neighbors"][node, heading], (heading + 2) % 4] = -1
    elif damage == "missing array":
        del arrays["neighbors"]
    else:
        arrays["positions"][0] += 3.0
    embedded.write_npz_atomic(path, arrays, embedded._scene_address("replica_like", "val", 2))  # a valid checksum
    embedded._SCENES.clear()
    again = load_scene("replica_like", "val", 2)
    assert np.array_equal(again.neighbors, first.neighbors) and np.array_equal(again.positions, first.positions)
    assert embedded.read_npz_checked(path, embedded._scene_address("replica_like", "val", 2))["neighbors"].shape


# ---------------------------------------------------------------------------- 23.3: counts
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


# ---------------------------------------------------------------------------- 23.4: one line, exit 2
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


class _NotATensor:
    pass


def test_a_pth_payload_weights_only_refuses_is_one_line(tmp_path, tiny_model, capsys):
    import io

    buffer = io.BytesIO()
    th.save({"weights": th.zeros(1_000_000), "other": _NotATensor()}, buffer)  # as large as the network
    path = _rewrite_zip(tiny_model, tmp_path / "pth.zip", {"policy.pth": buffer.getvalue()})
    from sb3_davnav.formats.model_files import load_model

    with pytest.raises(InputError, match=r"pth\.zip: its tensors hold objects torch's weights_only loader refuses"):
        load_model(path)
    _one_line(capsys, ["evaluate", str(path), "--episodes", "1", "-o", str(tmp_path / "e")], "weights_only")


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


def test_episodes_that_are_not_episodes_are_one_line(tmp_path):
    import gzip

    import gymnasium as gym

    from sb3_davnav.datasets.episodes import load_episodes

    with pytest.raises(InputError, match=r"episodes must be None, 'fixed' or a list of Episode, got a list holding in"):
        gym.make("AudioGoal-v0", episodes=[1, 2])
    path = tmp_path / "episodes.json.gz"
    path.write_bytes(gzip.compress(json.dumps({"episodes": [[1, 2]]}).encode()))
    with pytest.raises(InputError, match=r"episode 0 of .*episodes\.json\.gz must be a JSON object, got list"):
        load_episodes(path)


# ---------------------------------------------------------------------------- 23.6: silent acceptance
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


def test_a_run_made_on_a_gpu_resumes_on_the_cpu_with_device_cpu(tmp_path, tiny_run):
    folder = _run_folder(tmp_path, tiny_run, lambda d: d.update(device="cuda:7"))
    if th.cuda.device_count() > 7:
        pytest.skip("this machine has a cuda:7")
    with pytest.raises(InputError, match=r"device 'cuda:7': torch sees \d+ CUDA device"):
        resumed_config(folder)
    assert resumed_config(folder, device="cpu").device == "cpu"


def test_a_class_put_into_a_config_after_it_was_made_is_stored_by_name(tmp_path, tiny_run):
    cfg = tiny_run()
    cfg.policy_kwargs["activation_fn"] = th.nn.Tanh  # a config is mutable: run_training checks it again
    cfg.check()
    assert cfg.policy_kwargs["activation_fn"] == "torch.nn.modules.activation.Tanh"
    assert json.loads(json.dumps(cfg.to_json()))["policy_kwargs"]["activation_fn"] == cfg.policy_kwargs["activation_fn"]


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
