"""Training recipes: the cpu recipe is the default of train_config and the quickstart, the
thesis recipe is the thesis's settings exactly, and neither changes what is evaluated."""

import pytest

from sb3_davnav.envs.kinds import Condition
from sb3_davnav.training.config import QuickstartConfig, TrainChoice, TrainConfig, train_config
from sb3_davnav.training.recipes import CLONING_DEFAULTS, RECIPES, recipe


def test_the_cpu_recipe_is_the_default():
    assert TrainChoice().recipe == "cpu"
    cfg = train_config()
    assert cfg.recipe == "cpu" and cfg.cloning and cfg.env.kwargs["oracle_actions"] is True
    assert cfg.policy_kwargs["features_extractor_kwargs"]["audio_encoder"] == "spectrum"
    assert cfg.policy_kwargs["ortho_init"] is False and cfg.n_envs == 4
    assert cfg.timesteps == 0 and cfg.cloning["rounds"] == 1  # cloning the oracle, no PPO by default
    quick = QuickstartConfig().train_config()
    assert quick.recipe == "cpu" and quick.timesteps == 0 and quick.eval_freq == 0


def test_the_cpu_recipes_ppo_is_the_validated_fine_tuning_and_builds_as_given():
    from sb3_davnav.algorithms import DAVNavPPO
    from sb3_davnav.envs.kinds import env_config_for
    from sb3_davnav.formats.zoo import scheduled

    cpu = recipe("cpu")
    assert cpu.hyperparams["cloning_coef"] == "lin_1.0"  # as a zoo file writes it
    assert cpu.hyperparams["value_warmup"] == 30 and cpu.hyperparams["value_warmup_lr"] == 1e-3
    kwargs = scheduled(cpu.hyperparams)
    assert callable(kwargs["cloning_coef"]) and kwargs["cloning_coef"](1.0) == 1.0
    assert kwargs["cloning_coef"](0.25) == pytest.approx(0.25)  # decaying to 0 at the end of the run
    assert {k: v for k, v in kwargs.items() if k != "cloning_coef"} == {
        k: v for k, v in cpu.hyperparams.items() if k != "cloning_coef"}
    venv = env_config_for("davnav", "dynamic", map_size=32, **cpu.env_kwargs).make_vec(2, seed=0)
    try:
        model = DAVNavPPO("DAVNavPolicy", venv, policy_kwargs={"profile": "small"}, **kwargs)
        assert model.clones_oracle and model.value_warmup == 30
    finally:
        venv.close()


@pytest.mark.parametrize("model, entropy", [("davnav", 0.02), ("avwan", 0.02), ("avnav", 0.2)])
def test_the_thesis_recipe_is_the_thesis_settings(model, entropy):
    cfg = train_config(model, recipe="thesis")
    assert cfg.hyperparams == {"ent_coef": entropy}  # DAVNavPPO's defaults are the thesis's
    assert cfg.cloning == {} and "oracle_actions" not in cfg.env.kwargs
    assert cfg.policy_kwargs == {"profile": "small"} and cfg.n_envs == 5 and cfg.timesteps == 7_500_000


def test_settings_given_override_the_recipes():
    assert train_config(n_envs=2).n_envs == 2


def test_an_unknown_recipe_is_refused_naming_the_choices():
    with pytest.raises(ValueError, match="recipe"):
        train_config(recipe="gpu")
    assert set(RECIPES) == {"cpu", "thesis"} and recipe("cpu").name == "cpu"


def test_the_evaluated_env_is_the_same_under_both_recipes():
    condition = Condition("heard", "clean", "test")
    cpu = train_config(recipe="cpu").env.for_condition(condition)
    thesis = train_config(recipe="thesis").env.for_condition(condition)
    assert cpu.kwargs == thesis.kwargs and cpu.env_id == thesis.env_id


def test_cloning_settings_are_checked():
    cfg = train_config()
    assert cfg.cloning_settings()["epochs"] == 12
    assert set(cfg.cloning_settings()) == set(CLONING_DEFAULTS)
    with pytest.raises(ValueError, match="unknown"):
        TrainConfig(**{**vars(cfg), "cloning": {"demos": 10}})
    with pytest.raises(ValueError, match="oracle_share"):
        TrainConfig(**{**vars(cfg), "cloning": {"oracle_share": 2.0}})
    without_oracle = train_config(recipe="thesis")
    with pytest.raises(ValueError, match="oracle_actions"):
        TrainConfig(**{**vars(without_oracle), "cloning": {"decisions": 10}})
