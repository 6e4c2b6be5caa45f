"""VecNormalize and the action mask: the policy refuses a mask that is not 0/1, rl-zoo's
``normalize`` entry leaves the mask out, and evaluation uses a run's statistics."""

from __future__ import annotations

import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from stable_baselines3.common.vec_env import VecNormalize

from sb3_davnav.algorithms import DAVNavPPO
from sb3_davnav.common.errors import InputError, ModelFileError
from sb3_davnav.formats.zoo import normalize_kwargs
from sb3_davnav.policies import DAVNavPolicy

REPO = Path(__file__).resolve().parent.parent


def test_the_policy_refuses_a_mask_that_vecnormalize_scaled(tiny):
    vec = tiny.vec_env(n_envs=1, seed=0, policy="davnav")
    model = DAVNavPPO(DAVNavPolicy, vec, n_steps=8, policy_kwargs={"profile": "small", "hidden_size": 16})
    env = tiny.env("davnav")
    obs = tiny.observations(env, 4)
    model.predict(obs)  # 0/1 masks are fine
    # VecNormalize with its defaults scales every key, the mask too.
    normalizer = VecNormalize(tiny.vec_env(n_envs=1, seed=1, policy="davnav"))
    normalizer.reset()
    for _ in range(5):
        scaled, *_ = normalizer.step(np.array([env.n_actions // 2]))
    assert not np.isin(scaled["action_mask"], (0.0, 1.0)).all()
    with pytest.raises(ValueError, match=r"action_mask must hold only 0 and 1 .* pass norm_obs_keys without"):
        model.predict(scaled)
    # normalize's default leaves out the mask (and the spectrogram: the extractor's own).
    keys = normalize_kwargs(True, normalizer.observation_space, "test")["norm_obs_keys"]
    assert set(keys) == {"depth", "geometric_map"}
    kept = VecNormalize(tiny.vec_env(n_envs=1, seed=1, policy="davnav"), norm_obs_keys=keys)
    kept.reset()
    for _ in range(5):
        obs_kept, *_ = kept.step(np.array([env.n_actions // 2]))
    assert np.isin(obs_kept["action_mask"], (0.0, 1.0)).all()
    model.predict(obs_kept)


def test_rl_zoo_s_normalize_entry_is_read_as_rl_zoo_reads_it(tiny):
    space = tiny.env("davnav").observation_space
    assert normalize_kwargs("dict(norm_obs=True, norm_reward=False)", space, "f", gamma=0.9) == {
        "norm_obs": True, "norm_reward": False, "norm_obs_keys": ["depth", "geometric_map"], "gamma": 0.9,
    }
    assert normalize_kwargs({"norm_obs_keys": ["depth"]}, space, "f") == {"norm_obs_keys": ["depth"]}
    with pytest.raises(InputError, match=r"f: normalize's norm_obs_keys must not name action_mask"):
        normalize_kwargs({"norm_obs_keys": ["depth", "action_mask"]}, space, "f")
    with pytest.raises(InputError, match=r"f: unknown normalize key.s. norm_obs_key; allowed: "):
        normalize_kwargs({"norm_obs_key": ["depth"]}, space, "f")
    with pytest.raises(InputError, match="f: normalize must be true, a mapping or a dict"):
        normalize_kwargs(3, space, "f")


def _zoo_run(tiny_model: Path, folder: Path) -> Path:
    """``tiny_model`` in an rl-zoo run folder, with VecNormalize statistics of its env."""
    from sb3_davnav.formats.model_files import read_env_config

    env_id = "DAVNav-Small-Dynamic-v0"
    run = folder / "ppo_lstm" / f"{env_id}_1"
    (run / env_id).mkdir(parents=True)
    model_path = run / f"{env_id}.zip"
    shutil.copy(tiny_model, model_path)
    env_cfg, _ = read_env_config(model_path)
    vec = env_cfg.make_vec(1, seed=0)
    normalizer = VecNormalize(vec, norm_obs_keys=normalize_kwargs(True, vec.observation_space, "t")["norm_obs_keys"])
    normalizer.reset()
    for _ in range(3):
        normalizer.step(np.array([4]))
    normalizer.save(str(run / env_id / "vecnormalize.pkl"))
    vec.close()
    return model_path


@pytest.mark.slow
def test_evaluation_uses_the_vecnormalize_of_an_rl_zoo_run(tiny_model, tmp_path, monkeypatch):
    from sb3_davnav.evaluation.evaluate import AgentSpec, make_agent
    from sb3_davnav.formats.model_files import read_env_config

    model_path = _zoo_run(tiny_model, tmp_path)
    env_cfg, _ = read_env_config(model_path)
    agent = make_agent(AgentSpec(str(model_path), env_cfg))
    assert agent.obs_normalizer is not None and not agent.obs_normalizer.training
    seen = []
    predict = agent.model.predict
    monkeypatch.setattr(agent.model, "predict", lambda obs, **kw: (seen.append(obs), predict(obs, **kw))[1])
    env = env_cfg.make()
    obs, _ = env.reset(seed=0)
    agent.reset(0)
    agent.act(obs, env)
    expected = agent.obs_normalizer.normalize_obs(obs)
    for key in obs:
        assert np.allclose(seen[0][key], expected[key])
    assert not np.allclose(seen[0]["depth"], obs["depth"])
    assert np.array_equal(seen[0]["action_mask"], obs["action_mask"])
    env.close()
    # Without statistics beside it, the model sees the raw observations.
    plain = make_agent(AgentSpec(str(tiny_model), env_cfg))
    assert plain.obs_normalizer is None


def test_a_vecnormalize_pickle_that_names_other_code_is_refused(tmp_path):
    from sb3_davnav.formats.model_files import load_obs_normalizer

    env_id = "DAVNav-Small-Dynamic-v0"
    (tmp_path / env_id).mkdir()
    (tmp_path / f"{env_id}.zip").write_bytes(b"")

    class Evil:
        def __reduce__(self):
            import os

            return (os.system, ("echo owned",))

    (tmp_path / env_id / "vecnormalize.pkl").write_bytes(pickle.dumps(Evil()))
    with pytest.raises(ModelFileError, match=r"refusing to unpickle: it names the global 'posix.system'"):
        load_obs_normalizer(tmp_path / f"{env_id}.zip")


@pytest.mark.slow
def test_sb3_davnav_train_accepts_rl_zoo_s_normalize(tmp_path):
    """``normalize: true`` in a zoo file: VecNormalize over every key but the mask; the
    statistics are saved beside each model and read back for its evaluation."""
    from sb3_davnav.evaluation.evaluate import AgentSpec, make_agent
    from sb3_davnav.formats.model_files import read_env_config
    from sb3_davnav.training.config import train_config_from_zoo
    from sb3_davnav.training.run import run_training

    content = yaml.safe_load((REPO / "zoo_configs" / "davnav_small.yml").read_text())
    hp = content["DAVNav-Small-Dynamic-v0"]
    hp.update(n_timesteps=32, n_steps=16, batch_size=16, normalize=True)
    hp["env_kwargs"].update(map_size=32, max_episode_steps=6)
    hp["callback"] = [{"sb3_davnav.training.dagger.CloneOracleCallback": {"decisions": 20, "epochs": 1}}]
    config = tmp_path / "davnav.yml"
    config.write_text(yaml.safe_dump({"DAVNav-Small-Dynamic-v0": hp}))
    cfg = train_config_from_zoo(config, n_envs=1, vec_env="dummy", eval_freq=0, eval_episodes=1, final_episodes=0,
                                save_freq=16, workers=1)
    result = run_training(cfg, tmp_path / "run", progress=False)
    stats = {}
    for name in ("final", "cloned"):
        with open(tmp_path / "run" / f"{name}.vecnormalize.pkl", "rb") as f:
            stats[name] = pickle.load(f)
        assert set(stats[name].norm_obs_keys) == {"depth", "geometric_map"} and stats[name].gamma == 0.99
    # Each model keeps the statistics it was saved with (PPO went on updating them).
    assert stats["final"].obs_rms["depth"].count > stats["cloned"].obs_rms["depth"].count
    env_cfg, _ = read_env_config(result.model_path)
    agent = make_agent(AgentSpec(str(result.model_path), env_cfg))
    assert agent.obs_normalizer is not None
    assert np.allclose(agent.obs_normalizer.obs_rms["depth"].mean, stats["final"].obs_rms["depth"].mean)
    with pytest.raises(InputError, match="normalize's norm_obs_keys must not name action_mask"):
        hp["normalize"] = "dict(norm_obs_keys=['depth', 'action_mask'])"
        config.write_text(yaml.safe_dump({"DAVNav-Small-Dynamic-v0": hp}))
        train_config_from_zoo(config)
