"""Model files: the env a file carries, read back or inferred (also from rl-zoo run folders),
and files that cannot act in the env refused."""

from __future__ import annotations

import base64
import json
import os
import pickle
import sys
import zipfile
from collections import OrderedDict

import pytest
import yaml

import sb3_davnav  # noqa: F401
from sb3_davnav.algorithms import DAVNavPPO
from sb3_davnav.evaluation.evaluate import (
    ModelFileError,
    check_model_fits_env,
    env_config_for,
    load_model,
    read_env_config,
    save_model,
)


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
    agent.save(tmp_path / "plain.zip")  # no metadata: the env is read off the model's (pickled) spaces
    with pytest.raises(ModelFileError, match="trust-model-file"):
        read_env_config(tmp_path / "plain.zip")
    inferred, meta = read_env_config(tmp_path / "plain.zip", trust=True)
    assert {k: inferred.kwargs[k] for k in config.kwargs} == config.kwargs and meta["model"] == model
    assert inferred.make().observation_space == config.make().observation_space
    check_model_fits_env(load_model(tmp_path / "plain.zip", trust=True), inferred.make())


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


@pytest.mark.slow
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


# ---------------------------------------------------------------------------- hostile files
class _RunsCode:
    """Unpickled, it runs a shell command (as a hostile model file's pickle would)."""

    def __init__(self, command: str) -> None:
        self.command = command

    def __reduce__(self):
        return os.system, (self.command,)


def _pickled(obj) -> dict:
    return {":type:": "<class 'object'>", ":serialized:": base64.b64encode(pickle.dumps(obj)).decode()}


def _rewrite(source, target, data_changes=None, metadata=True):
    """A copy of the model file ``source`` with ``data_changes`` in its ``data`` entry (and
    without its sb3_davnav.json unless ``metadata``)."""
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for name in old.namelist():
            content = old.read(name)
            if name == "data":
                data = json.loads(content)
                data.update(data_changes or {})
                content = json.dumps(data).encode()
            if name != "sb3_davnav.json" or metadata:
                new.writestr(name, content)
    return target


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    """A DAV-Nav model file (never trained) with its env in the file."""
    config = env_config_for("davnav", map_size=24)
    agent = DAVNavPPO("DAVNavPolicy", config.make_vec(1), n_steps=8, policy_kwargs={"profile": "small"})
    return save_model(agent, tmp_path_factory.mktemp("model") / "model.zip", {**config.to_json(), "label": "mine"})


def test_a_model_file_is_loaded_without_unpickling_anything(tmp_path, model_file):
    marker = tmp_path / "ran"
    payload = _pickled(_RunsCode(f"touch {marker}"))
    # Every pickled entry a model file has carries code: the stored env and the run's settings rebuild them.
    data = json.loads(zipfile.ZipFile(model_file).read("data"))
    pickled = [k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v and k != "policy_class"]
    assert {"observation_space", "action_space", "lr_schedule", "clip_range"} <= set(pickled)
    hostile = _rewrite(model_file, tmp_path / "hostile.zip", {key: payload for key in pickled})
    for for_training in (False, True):
        model = load_model(hostile, for_training=for_training, hyperparams={"clip_range": 0.2})
        assert model.observation_space == DAVNavPPO.load(model_file).observation_space
    assert model.clip_range(1.0) == 0.2 and not marker.exists()
    with pytest.raises(ModelFileError, match="'notes' entry can only be read by unpickling it; pass --trust"):
        load_model(_rewrite(model_file, tmp_path / "other.zip", {"notes": payload}))
    assert not marker.exists()


def test_a_hostile_model_file_is_refused_with_exit_code_2_and_runs_nothing(tmp_path, capsys, model_file):
    from sb3_davnav.cli import main

    marker = tmp_path / "ran"
    # Without sb3-davnav's metadata (and no rl-zoo run folder) the spaces exist only as pickles.
    payload = {"observation_space": _pickled(_RunsCode(f"touch {marker}"))}
    hostile = _rewrite(model_file, tmp_path / "hostile.zip", payload, metadata=False)
    for argv in (["evaluate", str(hostile), "random", "--episodes", "1"], ["record", str(hostile), "--episodes", "1"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "unpickling" in err and "--trust-model-file" in err, err
    assert not marker.exists()
    # A policy class of any other module is refused by its name: the module is not imported.
    sys.modules.pop("this", None)
    this_s = base64.b64encode(b"\x80\x04\x8c\x04this\x8c\x01s\x93.").decode()  # the global this.s
    named = _rewrite(model_file, tmp_path / "named.zip", {"policy_class": {":serialized:": this_s}})
    assert main(["evaluate", str(named), "--episodes", "1"]) == 2
    assert "this.s policy, not a recurrent navigation policy" in capsys.readouterr().err
    assert "this" not in sys.modules


# ---------------------------------------------------------------------------- run folders
def test_a_run_folder_gives_the_model_rl_zoo_s_enjoy_loads(tiny_zoo_run):
    from sb3_davnav.formats.model_files import resolve_model_path

    path, note = resolve_model_path(tiny_zoo_run)
    assert path == tiny_zoo_run / "AudioGoal-v0.zip" and "as rl-zoo's enjoy loads by default" in note
    assert "best_model.zip (best)" in note and "rl_model_1000_steps.zip (last-checkpoint)" in note
    assert resolve_model_path(tiny_zoo_run, "best")[0] == tiny_zoo_run / "best_model.zip"
    assert resolve_model_path(tiny_zoo_run, "last-checkpoint")[0] == tiny_zoo_run / "rl_model_1000_steps.zip"
    latest, note = resolve_model_path(tiny_zoo_run.parent / "AudioGoal-v0")  # rl-zoo's --exp-id 0
    assert latest == path and "the latest run of" in note
    assert resolve_model_path(path) == (path, None)
    read_env_config(path)  # the run's config.yml gives the env


def test_a_folder_without_a_model_is_not_said_not_to_exist(tmp_path, tiny_zoo_run):
    from sb3_davnav.formats.model_files import resolve_model_path

    with pytest.raises(ModelFileError, match="is a folder without a model: expected an rl-zoo run") as error:
        resolve_model_path(tmp_path)
    assert "does not exist" not in str(error.value)
    with pytest.raises(ModelFileError, match=r"has no best model; it has: final \(DAVNav-v0.zip\)"):
        (tmp_path / "DAVNav-v0_3").mkdir()
        (tmp_path / "DAVNav-v0_3" / "DAVNav-v0.zip").write_bytes((tiny_zoo_run / "AudioGoal-v0.zip").read_bytes())
        resolve_model_path(tmp_path / "DAVNav-v0_3", "best")
