# Why static episodes fail (issue: reinforcement learning that improves on the cloned agent,
# item 3): davnav-static's failures are mostly agents that stand on the source without
# calling STOP (docs/probes.jsonl, "static-failures"); STOP is about 5 % of the oracle's
# labels. This plan clones the static task as the benchmark does and, against it, with
# the STOP labels weighted 3 times in the cross-entropy (cloning setting stop_weight),
# judged on 200 validation episodes per sound split.
#   sb3-davnav bench learning --config docs/ablations/static_stop.yml --log-root runs/static_stop --runs RUN
scenes: replica_like
profile: small
recipe: cpu
split: val
seeds: [0]
final_episodes: 200
eval_episodes: 0
baselines: []

runs:
  static-clone:
    model: davnav
    task: static
    timesteps: 0
    label: DAV-Nav (small), static, as the benchmark
    cloning: {decisions: 40000, epochs: 12}
  static-stop-weight-3:
    model: davnav
    task: static
    timesteps: 0
    label: DAV-Nav (small), static, STOP labels x3
    against: static-clone
    cloning: {decisions: 40000, epochs: 12, stop_weight: 3.0}
  static-dagger:         # DAgger: a second round of 40k decisions acted by the cloned learner,
    model: davnav        # labelled by the oracle (STOP where the learner stands on the source)
    task: static
    timesteps: 0
    label: DAV-Nav (small), static, DAgger (2 rounds)
    against: static-clone
    cloning: {decisions: 80000, rounds: 2, epochs: 12}
  static-dagger-horizon: # ... with the learner's episodes handed to the oracle after 40 decisions
    model: davnav        # (about 3x an oracle episode): fewer near-identical on-source states
    task: static         # of 170-decision failures, the same 80k decisions in all
    timesteps: 0
    label: DAV-Nav (small), static, DAgger (2 rounds), learner horizon 40
    against: static-clone
    cloning: {decisions: 80000, rounds: 2, epochs: 12, learner_horizon: 40}
