# DAV-Nav (the thesis): 3x3 waypoints with a planner, geometric map fused with spatial audio.
# full profile: the thesis model (512-d embeddings, 200-cell map); for GPUs; complex audio scenarios.
# PPO settings of the thesis (FACTS section 2): clip 0.1 and lr 2.5e-4 decaying linearly,
# 4 epochs of one minibatch (batch_size = n_steps * n_envs), 150 steps per rollout, 5 envs.
#
#   python -m rl_zoo3.train --algo ppo_lstm --env DAVNav-Dynamic-v0 --gym-packages sb3_davnav \
#       --conf-file zoo_configs/davnav_complex.yml --vec-env subproc --eval-freq -1 -tb runs/zoo
#
# (DAVNav-Static-v0 for the static task.) The id alone builds this model's env, so rl-zoo's own
# evaluation env (made without env_kwargs) works too. See zoo_configs/README.md for enjoy and video.
DAVNav-Dynamic-v0: &davnav
  policy: sb3_davnav.policies.DAVNavPolicy
  policy_kwargs: "dict(profile='full')"
  env_kwargs:
    scenes: replica_like
    action_space: waypoints
    waypoint_grid: 3
    maps: [geometric]
    map_size: 200  # geometric-map crop, 0.1 m cells
    complex_scenarios: true  # second sound, distractor, SpecAugment (thesis 5.3)
  n_envs: 5
  n_timesteps: !!float 7.5e6  # thesis: 10k updates x 150 steps x 5 envs
  n_steps: 150
  batch_size: 750
  n_epochs: 4
  learning_rate: lin_2.5e-4
  clip_range: lin_0.1
  ent_coef: 0.02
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
DAVNav-Static-v0:
  <<: *davnav
