# The learning benchmark: `sb3-davnav bench learning` (the package sb3_davnav/benchmarks/learning).
#
# Each run trains one small model with the named recipe on its scene family (replica_like
# unless it says scenes: mp3d_like) for each of its seeds, then evaluates it on the fixed test
# episodes with heard and unheard sounds (clean audio; complex audio too where the run trains
# on it). The tables give the mean over a run's seeds with its 95 % interval, the Runs table
# each seed. Each (run, seed) has its own folder, checkpoints and resumes, so the benchmark
# can be spread over several sittings or machines (docs/guide/cluster.md). How the budgets
# were sized: docs/learning.md, "The learning benchmark's budgets".
#
# Keys of the plan: scenes, profile, recipe, seeds (of every run that names none), split
# (test, the default; val: the final tables on validation episodes, for choosing a recipe,
# see docs/learning.md), final_episodes, eval_episodes, baselines, runs.
# Keys of a run: model (avnav, avwan, davnav), task (static, dynamic), complex (bool),
# scenes (replica_like, mp3d_like), seeds, label (its row's name), policy_kwargs (over the
# recipe's; features_extractor_kwargs merged key by key; a features_extractor_class of one's
# own by dotted path gets only its own kwargs, and needs bench learning --trust-model-file),
# policy (a policy class of one's own by dotted path, --trust-model-file too),
# eval_episodes (validation episodes per split of its learning curve, over the plan's),
# audio_ablation (bool: the spectrogram zeroed, the control), timesteps (PPO steps after
# the cloning; 0, the cpu recipe's default: none), cloning (overrides of the recipe's
# cloning of the oracle: decisions, rounds (DAgger), epochs, eval_every, oracle_share...),
# hyperparams (PPO's, over the recipe's), env_kwargs (training-only: the reward's terms),
# start_from (a run whose cloned policy this one fine-tunes, paired with it in the report),
# against (a run of the same task this one is paired with in the report), fold (the sound-class
# fold it trains and is tested on: 0-4, or classic, the default), folds (a list of folds: one
# run per fold, named <run>-fold<k>; docs/guide/folds.md), exploratory (true: chosen after its
# test figures were seen; its rows say so).
#
# DAV-Nav's and AV-WaN's decisions are waypoints (about 3 primitive steps each); AV-Nav's
# are primitive steps, so its episodes hold about three times as many decisions.

scenes: replica_like
profile: small
recipe: cpu
seeds: [0, 1, 2]
final_episodes: 100     # per sound split, the first episodes of the fixed test set
eval_episodes: 20       # validation episodes per split in each evaluation of the learning curve
baselines: [random, oracle]

runs:
  davnav-dynamic:
    model: davnav
    task: dynamic
    timesteps: 0
    cloning: {decisions: 40000, epochs: 12}
  davnav-dynamic-noaudio:      # the control: no learning curve (without audio the policy
    model: davnav                # walks 500-step failures: validated once on 20 episodes
    task: dynamic                # per split it took 55.6 minutes, without 24.8 on one core)
    audio_ablation: true
    timesteps: 0
    eval_episodes: 0
    cloning: {decisions: 40000, epochs: 12}
  davnav-static:
    model: davnav
    task: static
    timesteps: 0
    cloning: {decisions: 40000, epochs: 12}
  davnav-dynamic-complex:
    model: davnav
    task: dynamic
    complex: true
    timesteps: 0
    cloning: {decisions: 40000, epochs: 12}
  avwan-dynamic:
    model: avwan
    task: dynamic
    timesteps: 0
    cloning: {decisions: 30000, epochs: 12}
  avwan-static:
    model: avwan
    task: static
    timesteps: 0
    cloning: {decisions: 30000, epochs: 12}
  avnav-dynamic:
    model: avnav
    task: dynamic
    timesteps: 0
    cloning: {decisions: 80000, epochs: 8}
  avnav-static:
    model: avnav
    task: static
    timesteps: 0
    cloning: {decisions: 80000, epochs: 8}
  davnav-dynamic-ppo:          # PPO fine-tuning of davnav-dynamic's cloned policy (the same tensors,
    model: davnav                # seed by seed): the value head started at the mean return, 30
    task: dynamic                # critic-only updates at 1e-3, then the recipe's PPO with its cloning
    start_from: davnav-dynamic   # term; the settings that led on validation (docs/ablations/finetune.md)
    timesteps: 120000
    label: DAV-Nav (small) + PPO
    hyperparams: {value_warmup: 30, value_warmup_lr: 0.001, cloning_coef: 1.0}

  davnav-dynamic-ppo-decay:    # the same with the cloning term decaying linearly from 1.0 to 0 over
    model: davnav                # the 120k steps (rl-zoo's lin_1.0), which led on validation
    task: dynamic                # (docs/ablations/finetune.md, ft-cloning-decay: DSPL +11.6 / +8.9)
    start_from: davnav-dynamic
    timesteps: 120000
    label: DAV-Nav (small) + PPO, cloning term decaying
    hyperparams: {value_warmup: 30, value_warmup_lr: 0.001, cloning_coef: lin_1.0}
  davnav-dynamic-dagger:       # DAgger, the alternative to PPO that led on validation
    model: davnav                # (docs/ablations/finetune.md: dagger against more-decisions):
    task: dynamic                # round 1 as davnav-dynamic (40k decisions, the oracle and random
    timesteps: 0                 # moves), round 2 40k decisions acted by the cloned learner and
    label: DAV-Nav (small), DAgger   # labelled by the oracle, then 12 epochs on all 80k
    against: davnav-dynamic
    cloning: {decisions: 80000, rounds: 2, epochs: 12}
  davnav-static-dagger:        # the same on the static task, whose clones stand on the source
    model: davnav                # without STOP: the learner's own such states get the oracle's
    task: static                 # STOP label (docs/ablations/static_stop.md)
    timesteps: 0
    label: DAV-Nav (small), DAgger
    against: davnav-static
    cloning: {decisions: 80000, rounds: 2, epochs: 12}
  davnav-dynamic-dagger-ppo-decay:  # PPO with the decaying cloning term on top of DAgger's policy,
    model: davnav                # judged against plain cloning: on validation it added DSPL +5.2 / +4.7
    task: dynamic                # to DAgger (docs/ablations/finetune.md, dagger-ppo-decay)
    start_from: davnav-dynamic-dagger
    against: davnav-dynamic
    exploratory: true            # composed after both parts' test results
    timesteps: 120000
    label: DAV-Nav (small), DAgger + PPO, cloning term decaying
    hyperparams: {value_warmup: 30, value_warmup_lr: 0.001, cloning_coef: lin_1.0}
  davnav-static-dagger-ppo-decay:  # the dynamic task's best recipe on the static task, to compare
    model: davnav                # the two tasks' SR under one recipe (static DAgger's policy
    task: static                 # fine-tuned as davnav-dynamic-dagger-ppo-decay)
    start_from: davnav-static-dagger
    against: davnav-static
    exploratory: true            # never run on validation
    timesteps: 120000
    label: DAV-Nav (small), DAgger + PPO, cloning term decaying
    hyperparams: {value_warmup: 30, value_warmup_lr: 0.001, cloning_coef: lin_1.0}
  davnav-static-dagger-horizon:  # DAgger with the learner's episodes handed to the oracle after 40
    model: davnav                # decisions, which led on validation (docs/ablations/static_stop.md:
    task: static                 # SPL +6.9 / +1.0 against cloning, DAgger without it +3.0 / -2.9)
    timesteps: 0
    label: DAV-Nav (small), DAgger, learner horizon 40
    against: davnav-static
    cloning: {decisions: 80000, rounds: 2, epochs: 12, learner_horizon: 40}

  # Matterport3D-scale scenes (the thesis's MP3D columns beside them): mp3d_like has a 1 m
  # grid, larger homes and 16 kHz audio; the cloning budgets are raised so that the runs see
  # about as many episodes as on replica_like.
  davnav-dynamic-mp3d:
    model: davnav
    task: dynamic
    scenes: mp3d_like
    seeds: [0, 1, 2]
    timesteps: 0
    cloning: {decisions: 50000, epochs: 12}
  davnav-static-mp3d:
    model: davnav
    task: static
    scenes: mp3d_like
    seeds: [0, 1, 2]
    timesteps: 0
    cloning: {decisions: 50000, epochs: 12}
  avwan-dynamic-mp3d:
    model: avwan
    task: dynamic
    scenes: mp3d_like
    seeds: [0, 1, 2]
    timesteps: 0
    cloning: {decisions: 40000, epochs: 12}
  avwan-static-mp3d:
    model: avwan
    task: static
    scenes: mp3d_like
    seeds: [0, 1, 2]
    timesteps: 0
    cloning: {decisions: 40000, epochs: 12}
  avnav-dynamic-mp3d:
    model: avnav
    task: dynamic
    scenes: mp3d_like
    seeds: [0, 1]
    timesteps: 0
    cloning: {decisions: 100000, epochs: 8}
  avnav-static-mp3d:
    model: avnav
    task: static
    scenes: mp3d_like
    seeds: [0, 1]
    timesteps: 0
    cloning: {decisions: 100000, epochs: 8}

  # Over the sound-class folds (docs/guide/folds.md): every model x task on replica_like and
  # every model on the dynamic task on mp3d_like, trained and tested once per fold with one
  # seed (the intervals' unit is the (fold, seed) pair), each with the budget of its run above.
  # A fold's test episodes are its fixed set, the same for every model.
  davnav-dynamic-folds:
    model: davnav
    task: dynamic
    folds: [0, 1, 2, 3, 4]
    seeds: [0]
    timesteps: 0
    cloning: {decisions: 40000, epochs: 12}
  avwan-dynamic-folds:
    model: avwan
    task: dynamic
    folds: [0, 1, 2, 3, 4]
    seeds: [0]
    timesteps: 0
    cloning: {decisions: 30000, epochs: 12}
  avnav-dynamic-folds:
    model: avnav
    task: dynamic
    folds: [0, 1, 2, 3, 4]
    seeds: [0]
    timesteps: 0
    cloning: {decisions: 80000, epochs: 8}
  davnav-static-folds:
    model: davnav
    task: static
    folds: [0, 1, 2, 3, 4]
    seeds: [0]
    timesteps: 0
    cloning: {decisions: 40000, epochs: 12}
  avwan-static-folds:
    model: avwan
    task: static
    folds: [0, 1, 2, 3, 4]
    seeds: [0]
    timesteps: 0
    cloning: {decisions: 30000, epochs: 12}
  avnav-static-folds:
    model: avnav
    task: static
    folds: [0, 1, 2, 3, 4]
    seeds: [0]
    timesteps: 0
    cloning: {decisions: 80000, epochs: 8}
  davnav-dynamic-mp3d-folds:
    model: davnav
    task: dynamic
    scenes: mp3d_like
    folds: [0, 1, 2, 3, 4]
    seeds: [0]
    timesteps: 0
    cloning: {decisions: 50000, epochs: 12}
  avwan-dynamic-mp3d-folds:
    model: avwan
    task: dynamic
    scenes: mp3d_like
    folds: [0, 1, 2, 3, 4]
    seeds: [0]
    timesteps: 0
    cloning: {decisions: 40000, epochs: 12}
  avnav-dynamic-mp3d-folds:
    model: avnav
    task: dynamic
    scenes: mp3d_like
    folds: [0, 1, 2, 3, 4]
    seeds: [0]
    timesteps: 0
    cloning: {decisions: 100000, epochs: 8}
