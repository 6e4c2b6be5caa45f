# Ablation of docs/learning.md: The cpu recipe with the small extractor's CNN audio encoder instead of the spectrum MLP.
# Everything else as zoo_configs/davnav_small.yml (behaviour cloning of the oracle, 20k decisions,
# 12 epochs, no PPO; validated only after the last epoch). Run:
#   sb3-davnav train --config docs/ablations/cnn_audio.yml --task dynamic --final-episodes 50 \
#       --eval-episodes 10 --log-dir runs/ablation-cnn_audio
DynamicAudioGoal-v0:
  policy: sb3_davnav.policies.DAVNavPolicy
  policy_kwargs: dict(profile='small', ortho_init=False, features_extractor_kwargs=dict(audio_normalization='log', mask_features=True))
  env_kwargs:
    scenes: replica_like
    oracle_actions: true
    action_space: waypoints
    waypoint_grid: 3
    maps:
    - geometric
    map_size: 64
  n_envs: 4
  n_timesteps: 0
  n_steps: 128
  batch_size: 256
  n_epochs: 4
  learning_rate: 0.0001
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
      eval_every: 0
      eval_episodes: 10
  - sb3_davnav.evaluation.callbacks.NavigationMetricsCallback
  - sb3_davnav.evaluation.callbacks.NavigationEvalCallback:
      eval_freq: 25000
      n_eval_episodes: 20
