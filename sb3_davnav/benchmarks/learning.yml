# The learning benchmark: `sb3-davnav bench learning` (see sb3_davnav/benchmarks/learning.py).
#
# Each run trains one small model with the named recipe on replica_like, then evaluates it
# on the fixed test episodes with heard and unheard sounds (clean audio; complex audio too
# where the run trains on it). The budgets are sized so that each run takes at most 45
# minutes on a 2-core CPU (behaviour cloning, PPO and the final evaluation together); a run
# checkpoints and resumes, so the benchmark can be spread over several sittings.
#
# Keys of a run: model (avnav, avwan, davnav), task (static, dynamic), complex (bool),
# eval_episodes (validation episodes per split of its learning curve, over the plan's),
# audio_ablation (bool: the spectrogram zeroed, the control), timesteps (PPO steps after
# the cloning; 0, the cpu recipe's default: none), cloning (overrides of the recipe's
# cloning of the oracle: decisions, epochs, eval_every, oracle_share...).
#
# DAV-Nav's and AV-WaN's decisions are waypoints (about 3 primitive steps each); AV-Nav's
# are primitive steps, so its episodes hold about three times as many decisions.

scenes: replica_like
profile: small
recipe: cpu
seeds: [0]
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
