"""Model files: the env a file carries, read back or inferred (also from rl-zoo run folders),
and files that cannot act in the env refused."""

from __future__ import annotations

from collections import OrderedDict

import pytest
import yaml

import sb3_davnav  # noqa: F401
from sb3_davnav.algorithms import DAVNavPPO
from sb3_davnav.evaluation import (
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
