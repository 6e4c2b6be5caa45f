# Issue 33 probes on a validation fold: the cloned DAV-Nav (small, the cpu recipe's cloning,
# shrunk to 10k decisions and 8 epochs to fit a shared 2-core machine) against one change
# at a time: an audio encoder that reads time, level + equalisation, background noise.
# Sound-class fold 0: heard = fold 0's training classes, unheard = fold 0's val classes
# (docs/guide/folds.md); val scenes; 100 episodes per sound split; never a test episode.
# Run (one (run, seed) at a time):
#   nice -n 19 sb3-davnav bench learning --config docs/ablations/sound_diversity.yml \
#       --log-root runs/sound_diversity --runs RUN --threads 1
scenes: replica_like
profile: small
recipe: cpu
split: val
seeds: [0]
final_episodes: 100
eval_episodes: 0
baselines: []

runs:
  clone:                  # the control: the recipe's cloning, shrunk
    model: davnav
    task: dynamic
    fold: 0
    seeds: [0, 1]
    timesteps: 0
    cloning: {decisions: 10000, epochs: 8}
  clone-temporal:         # the audio encoder that reads time (policies/temporal.py)
    model: davnav
    task: dynamic
    fold: 0
    seeds: [0, 1]
    timesteps: 0
    cloning: {decisions: 10000, epochs: 8}
    against: clone
    label: DAV-Nav (small), temporal audio encoder
    policy_kwargs:
      features_extractor_kwargs: {audio_encoder: temporal}
  clone-level-eq:         # a level (+-6 dB) and a tilt (+-2 dB/octave) per training episode
    model: davnav
    task: dynamic
    fold: 0
    timesteps: 0
    cloning: {decisions: 10000, epochs: 8}
    against: clone
    label: DAV-Nav (small), level and tilt augmented
    env_kwargs: {gain_range: [-6.0, 6.0], tilt_range: [-2.0, 2.0]}
  clone-noise:            # diffuse pink noise at 10-30 dB SNR, the same in both ears
    model: davnav
    task: dynamic
    fold: 0
    timesteps: 0
    cloning: {decisions: 10000, epochs: 8}
    against: clone
    label: DAV-Nav (small), background noise 10-30 dB
    env_kwargs: {noise_snr_range: [10.0, 30.0]}
