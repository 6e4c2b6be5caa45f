# AV-Nav (Chen et al. 2020): raw actions (STOP, FORWARD, LEFT, RIGHT), depth + audio, no maps.
# small profile (fewer channels, 128-d embeddings, 64-cell map): for CPUs; complex audio scenarios.
# The cpu training recipe (sb3_davnav/recipes.py, docs/learning.md): the policy first clones
# the shortest-path oracle (CloneOracleCallback: 20,000 recorded decisions, 12 epochs,
# validation episodes every 4 epochs), then PPO runs for n_timesteps (0: none, the recipe's
# default; `-n 50000` adds PPO: constant lr 1e-4, clip 0.1, 128-step rollouts of 4 envs).
# The thesis's PPO settings are in the full-profile files.
#
#   python -m rl_zoo3.train --algo ppo_lstm --env AVNav-Small-Dynamic-v0 --gym-packages sb3_davnav \
#       --conf-file zoo_configs/avnav_complex_small.yml --vec-env subproc --eval-freq -1 -tb runs/zoo
#
# (AVNav-Small-Static-v0 for the static task.) The id alone builds this model's env, so rl-zoo's own
# evaluation env (made without env_kwargs) works too. See zoo_configs/README.md for enjoy and video.
AVNav-Small-Dynamic-v0: &avnav
  policy: sb3_davnav.policies.AVNavPolicy
  policy_kwargs: "dict(profile='small', ortho_init=False, features_extractor_kwargs=dict(audio_normalization='none', audio_encoder='spectrum', mask_features=False))"
  env_kwargs:
    scenes: replica_like
    oracle_actions: true  # the oracle's action in info, for the cloning (training only)
    action_space: raw
    complex_scenarios: true  # second sound, distractor, SpecAugment (thesis 5.3)
  n_envs: 4
  n_timesteps: 0  # PPO steps after the cloning
  n_steps: 128
  batch_size: 256
  n_epochs: 4
  learning_rate: !!float 1e-4
  clip_range: 0.1
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  gamma: 0.99
  gae_lambda: 0.95
  normalize_advantage: true
  callback:
    - sb3_davnav.training.dagger.CloneOracleCallback:
        decisions: 20000
        epochs: 12
        eval_every: 4
        eval_episodes: 10
    - sb3_davnav.evaluation.callbacks.NavigationMetricsCallback
    - sb3_davnav.evaluation.callbacks.NavigationEvalCallback:
        eval_freq: 25000
        n_eval_episodes: 20

# The static task: the same agent; its training episodes all have a static source.
AVNav-Small-Static-v0:
  <<: *avnav
