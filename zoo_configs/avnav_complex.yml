# AV-Nav (Chen et al. 2020): raw actions (STOP, FORWARD, LEFT, RIGHT), depth + audio, no maps.
# full profile: the thesis model (512-d embeddings, 200-cell map); for GPUs; complex audio scenarios.
# PPO settings of the thesis (FACTS section 2): clip 0.1 and lr 2.5e-4 decaying linearly,
# 4 epochs of one minibatch (batch_size = n_steps * n_envs), 150 steps per rollout, 5 envs.
#
#   python -m rl_zoo3.train --algo ppo_lstm --env AVNav-Dynamic-v0 --gym-packages sb3_davnav \
#       --conf-file zoo_configs/avnav_complex.yml --vec-env subproc --eval-freq -1 -tb runs/zoo
#
# (AVNav-Static-v0 for the static task.) The id alone builds this model's env, so rl-zoo's own
# evaluation env (made without env_kwargs) works too. See zoo_configs/README.md for enjoy and video.
AVNav-Dynamic-v0: &avnav
  policy: sb3_davnav.policies.AVNavPolicy
  policy_kwargs: "dict(profile='full')"
  env_kwargs:
    scenes: replica_like
    action_space: raw
    complex_scenarios: true  # second sound, distractor, SpecAugment (thesis 5.3)
  n_envs: 5
  n_timesteps: !!float 7.5e6  # thesis: 10k updates x 150 steps x 5 envs
  n_steps: 150
  batch_size: 750
  n_epochs: 4
  learning_rate: lin_2.5e-4
  clip_range: lin_0.1
  ent_coef: 0.2
  vf_coef: 0.5
  max_grad_norm: 0.5
  gamma: 0.99
  gae_lambda: 0.95
  normalize_advantage: true
  callback:
    - sb3_davnav.evaluation.callbacks.NavigationMetricsCallback
    - sb3_davnav.evaluation.callbacks.NavigationEvalCallback:
        eval_freq: 50000
        n_eval_episodes: 20

# The static task: the same agent; its training episodes all have a static source.
AVNav-Static-v0:
  <<: *avnav
