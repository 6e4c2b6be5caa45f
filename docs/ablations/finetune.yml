# PPO fine-tuning of the cloned DAV-Nav (issue: reinforcement learning that improves on the
# cloned agent), judged on validation episodes only: each run starts from the `clone` run's
# cloned policy of the same seed (start_from: the same tensors, no second cloning) and
# changes one thing against `ft-recipe` (the cpu recipe's PPO as it is), then plays 200
# validation episodes per sound split (val scenes; heard = the training sounds, unheard =
# the val sounds). The report pairs each run with its start on the same episodes
# ("What improving on the cloned agent bought"; DAgger and its control against clone too). Every probe is logged in docs/probes.jsonl.
# Run (resumable, one (run, seed) at a time per core):
#   sb3-davnav bench learning --config docs/ablations/finetune.yml --log-root runs/finetune --runs RUN
scenes: replica_like
profile: small
recipe: cpu
split: val
seeds: [0]
final_episodes: 200
eval_episodes: 0       # no learning curve during the cloning: the final table is the judge
baselines: []

runs:
  clone:                 # the benchmark's davnav-dynamic: 40k decisions, 12 epochs, no PPO
    model: davnav
    task: dynamic
    timesteps: 0
    cloning: {decisions: 40000, epochs: 12}
  ft-recipe:             # the cpu recipe's PPO: lr 1e-4, clip 0.1, 4 x 128 steps, 4 epochs of
    model: davnav        # 2 minibatches, entropy 0.01, cloning term 1.0, value warm-up 5 updates
    task: dynamic
    start_from: clone
    timesteps: 40000
    hyperparams: {cloning_coef: 1.0, value_warmup: 5, value_warmup_lr: null}
    label: DAV-Nav (small) + PPO, the recipe's
  ft-critic:             # a critic-only phase of 30 updates (15k steps) before the actor moves
    model: davnav
    task: dynamic
    start_from: clone
    timesteps: 40000
    label: DAV-Nav (small) + PPO, critic first
    hyperparams: {value_warmup: 30, cloning_coef: 1.0, value_warmup_lr: null}
  ft-critic-warmup:      # ... and the actor's step rising over the next 30 updates (PIRLNav)
    model: davnav
    task: dynamic
    start_from: clone
    timesteps: 40000
    label: DAV-Nav (small) + PPO, critic first, actor warm-up
    hyperparams: {value_warmup: 30, actor_warmup: 30, cloning_coef: 1.0, value_warmup_lr: null}
  ft-no-entropy:         # no entropy bonus: it pulls the cloned policy's sharp choices apart
    model: davnav
    task: dynamic
    start_from: clone
    timesteps: 40000
    label: DAV-Nav (small) + PPO, no entropy bonus
    hyperparams: {ent_coef: 0.0, cloning_coef: 1.0, value_warmup: 5, value_warmup_lr: null}
  ft-no-cloning-term:    # PPO on the task's reward alone
    model: davnav
    task: dynamic
    start_from: clone
    timesteps: 40000
    label: DAV-Nav (small) + PPO, no cloning term
    hyperparams: {cloning_coef: 0.0, value_warmup: 5, value_warmup_lr: null}
  ft-target-kl:          # a KL limit per update (SB3's target_kl)
    model: davnav
    task: dynamic
    start_from: clone
    timesteps: 40000
    label: DAV-Nav (small) + PPO, target_kl 0.01
    hyperparams: {target_kl: 0.01, cloning_coef: 1.0, value_warmup: 5, value_warmup_lr: null}
  dagger:                # the alternative to PPO: DAgger, a second round of 40k decisions where
    model: davnav        # the cloned learner acts and the oracle labels, then cloning on all 80k
    task: dynamic
    timesteps: 0
    label: DAV-Nav (small), DAgger (2 rounds)
    against: clone
    cloning: {decisions: 80000, rounds: 2, epochs: 12}
  more-decisions:        # ... against as many decisions in one round (the oracle and random moves)
    model: davnav
    task: dynamic
    timesteps: 0
    label: DAV-Nav (small), 80k decisions
    against: clone
    cloning: {decisions: 80000, epochs: 12}
  # After the probes above: their value function never learned (explained variance 0.0-0.1
  # all along, ft-critic's 30 critic-only updates included): its head starts near 0 while
  # the returns are near 10, and at 1e-4 Adam moves it about 1e-4 per step. Since then a
  # warm-up's first update sets the
  # head's bias to the rollout's mean return; value_warmup_lr is the warm-up's own rate
  # (commit e501048).
  ft-value-start:        # the recipe's PPO with that start and the warm-up at 1e-3
    model: davnav
    task: dynamic
    start_from: clone
    timesteps: 40000
    label: DAV-Nav (small) + PPO, value head started
    hyperparams: {value_warmup_lr: 0.001, cloning_coef: 1.0, value_warmup: 5}
  ft-value-start-critic30:   # ... and 30 critic-only updates
    model: davnav
    task: dynamic
    start_from: clone
    timesteps: 40000
    label: DAV-Nav (small) + PPO, value head started, critic first
    hyperparams: {value_warmup_lr: 0.001, value_warmup: 30, cloning_coef: 1.0}
  ft-value-start-no-cloning-term:   # ... PPO on the reward alone, with that critic
    model: davnav
    task: dynamic
    start_from: clone
    timesteps: 40000
    label: DAV-Nav (small) + PPO, value head started, no cloning term
    hyperparams: {value_warmup_lr: 0.001, cloning_coef: 0.0, value_warmup: 5}
  ft-value-start-critic30-120k:   # ... three times as long (the benchmark's davnav-dynamic-ppo)
    model: davnav
    task: dynamic
    start_from: clone
    timesteps: 120000
    label: DAV-Nav (small) + PPO, value head started, critic first, 120k steps
    hyperparams: {value_warmup_lr: 0.001, value_warmup: 30, cloning_coef: 1.0}
  # Next (not run yet): against ft-value-start-critic30-120k, one change each.
  ft-slack:              # the reward's time term five times the thesis's (-0.05 per primitive step)
    model: davnav
    task: dynamic
    start_from: clone
    timesteps: 120000
    label: DAV-Nav (small) + PPO, value head started, critic first, 120k steps, slack -0.05
    hyperparams: {value_warmup_lr: 0.001, value_warmup: 30, cloning_coef: 1.0}
    env_kwargs: {slack_reward: -0.05}
  ft-long:               # three times as long again (360k steps, about 36 min on one core)
    model: davnav
    task: dynamic
    start_from: clone
    timesteps: 360000
    label: DAV-Nav (small) + PPO, value head started, critic first, 360k steps
    hyperparams: {value_warmup_lr: 0.001, value_warmup: 30, cloning_coef: 1.0}
  ft-cloning-decay:      # the cloning term decaying linearly from 1.0 to 0 over the 120k steps
    model: davnav        # (rl-zoo's lin_1.0): imitation early, the task's reward alone at the end
    task: dynamic
    start_from: clone
    timesteps: 120000
    label: DAV-Nav (small) + PPO, value head started, critic first, 120k steps, cloning term decaying
    hyperparams: {value_warmup_lr: 0.001, value_warmup: 30, cloning_coef: lin_1.0}
  ft-cloning-decay-pitch:  # ft-cloning-decay with each training episode's sound played 0.6x to
    model: davnav        # 1.6x as fast (env pitch_range: every frequency scaled), against the
    task: dynamic        # unheard classes' limit (probe unheard-limit); evaluated as it is
    start_from: clone
    timesteps: 120000
    label: DAV-Nav (small) + PPO, cloning term decaying, sounds pitched 0.6-1.6x
    hyperparams: {value_warmup_lr: 0.001, value_warmup: 30, cloning_coef: lin_1.0}
    env_kwargs: {pitch_range: [0.6, 1.6]}
  clone-pitch:           # the clone with the oracle's demonstrations heard at 0.6x to 1.6x pitch
    model: davnav
    task: dynamic
    timesteps: 0
    label: DAV-Nav (small), sounds pitched 0.6-1.6x
    against: clone
    cloning: {decisions: 40000, epochs: 12}
    env_kwargs: {pitch_range: [0.6, 1.6]}
  dagger-ppo:            # PPO on top of DAgger: dagger's policy fine-tuned as the 120k probe
    model: davnav
    task: dynamic
    start_from: dagger
    timesteps: 120000
    label: DAV-Nav (small), DAgger (2 rounds) + PPO, 120k steps
    hyperparams: {value_warmup_lr: 0.001, value_warmup: 30, cloning_coef: 1.0}
  dagger-ppo-decay:      # PPO with the decaying cloning term on top of DAgger
    model: davnav
    task: dynamic
    start_from: dagger
    timesteps: 120000
    label: DAV-Nav (small), DAgger (2 rounds) + PPO, 120k steps, cloning term decaying
    hyperparams: {value_warmup_lr: 0.001, value_warmup: 30, cloning_coef: lin_1.0}
