"""The training-only signals of an AudioGoal env: the reward's terms (progress to where the
source stood when the agent moved, slack, success, wrong STOP), the start-distance range of
sampled episodes and its curriculum, the oracle's action in ``info``, and the pitch
augmentation of the target's sound."""

import pytest

import sb3_davnav  # noqa: F401
from sb3_davnav.envs import MOVE_FORWARD, STOP, TURN_LEFT, AudioGoalEnv
from sb3_davnav.evaluation.callbacks import StartDistanceCurriculum


def moving_env(**kwargs):
    return AudioGoalEnv("replica_like", dynamic=True, dynamic_fraction=1.0, move_probability=1.0, **kwargs)


def test_progress_is_measured_to_where_the_source_stood_when_the_agent_moved():
    env = moving_env(reward_scale=1.0)
    env.reset(seed=3)
    hops, grid = env.scene.hops, env.scene.grid_size
    source_moves = 0
    for step in range(40):
        agent_before, source_before = env.agent_node, env.source.node
        action = MOVE_FORWARD if step % 3 else TURN_LEFT
        reward, terminated, truncated, _ = env.primitive_step(action)
        expected = -0.01 + (hops[agent_before, source_before] - hops[env.agent_node, source_before]) * grid
        assert reward == pytest.approx(expected)
        source_moves += env.source.node != source_before
        if terminated or truncated:
            break
    assert source_moves > 5  # the source did move: its moves earned nothing


def test_an_idle_step_earns_the_slack_alone_while_the_source_moves():
    env = moving_env(reward_scale=1.0, slack_reward=-0.05)
    env.reset(seed=1)
    moved = 0
    for _ in range(10):
        before = env.source.node
        reward, _, _, _ = env.idle_step()
        moved += env.source.node != before
        assert reward == pytest.approx(-0.05)
    assert moved > 0


def test_stop_rewards_success_and_wrong_stops_as_configured():
    env = AudioGoalEnv("replica_like", success_reward=7.0, wrong_stop_reward=-2.0, slack_reward=0.0)
    env.reset(seed=0)
    reward, terminated, _, info = env.primitive_step(STOP)  # the start is >= 4 hops away
    assert terminated and not info["success"] and reward == pytest.approx(-2.0)
    env.reset(seed=0)
    while (action := env.oracle_action()) != STOP:
        env.primitive_step(action)
    reward, terminated, _, info = env.primitive_step(STOP)
    assert terminated and info["success"] and reward == pytest.approx(7.0)


def test_the_thesis_reward_is_the_default():
    env = AudioGoalEnv("replica_like")
    assert (env.slack_reward, env.success_reward, env.wrong_stop_reward) == (-0.01, 10.0, 0.0)
    assert env.start_hops == (4, None)


@pytest.mark.parametrize("value", [(0, 5), (5, 4), (4,), "4-6", (4.5, 6), (True, 6)])
def test_a_bad_start_range_is_refused_naming_it(value):
    with pytest.raises((ValueError, TypeError), match="start_hops"):
        AudioGoalEnv("replica_like", start_hops=value)


@pytest.mark.parametrize("field", ["slack_reward", "success_reward", "wrong_stop_reward", "reward_scale"])
def test_reward_terms_must_be_finite_numbers(field):
    with pytest.raises(TypeError, match=field):
        AudioGoalEnv("replica_like", **{field: "1"})
    with pytest.raises(ValueError, match=field):
        AudioGoalEnv("replica_like", **{field: float("nan")})


def test_sampled_episodes_keep_to_the_start_range_and_fixed_sets_ignore_it():
    env = AudioGoalEnv("replica_like", start_hops=(1, 3))
    distances = []
    for seed in range(30):
        env.reset(seed=seed)
        distances.append(env.scene.hops[env.agent_node, env.source.node])
    assert min(distances) >= 1 and max(distances) <= 3
    env.set_start_hops((4, None))
    env.reset(seed=0)
    assert env.scene.hops[env.agent_node, env.source.node] >= 4
    plain = AudioGoalEnv("replica_like", split="test").fixed_episode_set(20)
    ranged = AudioGoalEnv("replica_like", split="test", start_hops=(1, 2)).fixed_episode_set(20)
    assert plain == ranged


def test_the_curriculum_widens_the_start_range_with_the_step_count():
    curriculum = StartDistanceCurriculum(full_at_step=1000, start_max_hops=6)
    assert curriculum.max_hops(0) == 6
    assert 6 < curriculum.max_hops(500) < curriculum.max_hops(999)
    assert curriculum.max_hops(1000) is None and curriculum.max_hops(10**6) is None
    bounded = StartDistanceCurriculum(full_at_step=100, start_max_hops=5, end_max_hops=9)
    assert bounded.max_hops(50) == 7 and bounded.max_hops(100) == 9
    with pytest.raises(ValueError):
        StartDistanceCurriculum(full_at_step=10, start_max_hops=2, min_hops=4)


def test_the_curriculum_sets_the_range_on_every_training_env():
    from sb3_davnav.envs.kinds import env_config_for

    venv = env_config_for("davnav", "static", map_size=32).make_vec(2, seed=0)
    curriculum = StartDistanceCurriculum(full_at_step=100, start_max_hops=5)

    class Model:  # what BaseCallback.init_callback reads
        num_timesteps = 0

        def get_env(self):
            return venv

        logger = type("L", (), {"record": lambda *a, **k: None})()

    curriculum.init_callback(Model())
    curriculum.on_training_start({}, {})
    assert venv.get_attr("start_hops") == [(4, 5), (4, 5)]
    venv.close()


def test_evaluation_envs_drop_the_training_only_kwargs():
    from sb3_davnav.envs.kinds import Condition, EnvConfig

    cfg = EnvConfig(
        "DynamicAudioGoal-v0",
        {
            "slack_reward": 0.0,
            "wrong_stop_reward": -1.0,
            "start_hops": [1, 3],
            "oracle_actions": True,
            "pitch_range": [0.7, 1.4],
            "reward_scale": 1.0,
        },
    )
    evaluated = cfg.for_condition(Condition("heard", "clean", "test")).kwargs
    assert not {"slack_reward", "wrong_stop_reward", "start_hops", "oracle_actions", "pitch_range"} & set(evaluated)
    assert evaluated["reward_scale"] == 1.0


def test_the_pitch_augmentation_draws_per_episode_from_its_seed_and_changes_only_the_sound():
    plain = AudioGoalEnv("replica_like", dynamic=True)
    pitched = AudioGoalEnv("replica_like", dynamic=True, pitch_range=(0.6, 1.6))
    again = AudioGoalEnv("replica_like", dynamic=True, pitch_range=(0.6, 1.6))
    factors = []
    for seed in range(6):
        obs_plain, _ = plain.reset(seed=seed)
        obs, _ = pitched.reset(seed=seed)
        obs_again, _ = again.reset(seed=seed)
        assert pitched.episode == plain.episode  # the same episode: start, source, sound
        assert 0.6 <= pitched.pitch <= 1.6 and pitched.pitch == round(pitched.pitch, 2)
        assert again.pitch == pitched.pitch and (obs["spectrogram"] == obs_again["spectrogram"]).all()
        assert (obs["depth"] == obs_plain["depth"]).all()
        assert pitched.pitch == 1.0 or (obs["spectrogram"] != obs_plain["spectrogram"]).any()
        factors.append(pitched.pitch)
        for _ in range(8):  # the source moves as it does without the augmentation
            plain.primitive_step(MOVE_FORWARD)
            pitched.primitive_step(MOVE_FORWARD)
            assert pitched.source.node == plain.source.node
    assert len(set(factors)) > 3
    assert plain.pitch == 1.0


@pytest.mark.parametrize("value", [0.5, (0.1, 1.0), (1.5, 1.2), (1.0, 5.0), ("a", 1.0)])
def test_a_bad_pitch_range_names_the_field(value):
    with pytest.raises((ValueError, TypeError), match="pitch_range"):
        AudioGoalEnv("replica_like", pitch_range=value)
