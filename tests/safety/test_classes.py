"""The class allow-lists (sb3_davnav.safety.classes): a run folder or an rl-zoo file is plain
data; the classes it names are allow-listed ones unless trusted, refused in one line."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
import torch as th
import yaml
from stable_baselines3.common.callbacks import BaseCallback

from sb3_davnav.cli import main
from sb3_davnav.common.errors import InputError
from sb3_davnav.training.config import TrainConfig, train_config_from_zoo
from sb3_davnav.training.run import resumed_config

REPO = Path(__file__).resolve().parents[2]


class Marker(BaseCallback):
    """A callback of no allow-listed package: a run folder naming it needs trust."""

    def _on_step(self) -> bool:
        return True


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
    folder = _run_folder(tmp_path, tiny_run, lambda d: d.update(callbacks=["test_classes.Marker"]))
    with pytest.raises(InputError, match=r"'test_classes.Marker' is not a stable_baselines3.*--trust-model-file"):
        resumed_config(folder)
    cfg = resumed_config(folder, trust=True)
    assert cfg.resolve(trust=True).callbacks == [(Marker, {})]
    # Trust lifts the package limit, not the kind: a callback must still be a callback.
    folder = _run_folder(tmp_path / "b", tiny_run, lambda d: d.update(callbacks=["subprocess.Popen"]))
    with pytest.raises(InputError, match=r"is not a stable_baselines3.common.callbacks.BaseCallback subclass"):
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
    entry["callback"].insert(0, {"test_classes.Marker": {}})
    config = tmp_path / "zoo.yml"
    config.write_text(yaml.safe_dump(content))
    with pytest.raises(InputError, match=r"callback 'test_classes.Marker' is not .*--trust-model-file"):
        train_config_from_zoo(config, "dynamic")
    assert train_config_from_zoo(config, "dynamic", trust=True).callbacks == [{"test_classes.Marker": {}}]
    entry["policy_kwargs"] = "dict(profile=__import__('os').getcwd())"
    config.write_text(yaml.safe_dump(content))
    assert main(["train", "--config", str(config), "--log-dir", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "policy_kwargs holds" in err and "--trust-model-file" in err


def test_a_class_given_to_a_config_is_stored_by_name(tmp_path, tiny_run):
    cfg = tiny_run()
    cfg = dataclasses.replace(cfg, policy_kwargs={**cfg.policy_kwargs, "activation_fn": th.nn.Tanh})
    assert cfg.policy_kwargs["activation_fn"] == "torch.nn.modules.activation.Tanh"
    assert json.loads(json.dumps(cfg.to_json()))["policy_kwargs"]["activation_fn"] == cfg.policy_kwargs["activation_fn"]


def test_a_run_made_on_a_gpu_resumes_on_the_cpu_with_device_cpu(tmp_path, tiny_run):
    folder = _run_folder(tmp_path, tiny_run, lambda d: d.update(device="cuda:7"))
    if th.cuda.device_count() > 7:
        pytest.skip("this machine has a cuda:7")
    with pytest.raises(InputError, match=r"device 'cuda:7': torch sees \d+ CUDA device"):
        resumed_config(folder)
    assert resumed_config(folder, device="cpu").device == "cpu"
