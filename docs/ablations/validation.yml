# The recipe's choices judged on validation episodes only (docs/learning.md, "Choosing on
# validation episodes"): the cpu recipe as it was against the candidate raw_no_mask (the raw
# spectrogram, no mask input), two seeds each; raw_no_mask won (validation.md) and is the cpu
# recipe since 2026-12-17, so the old recipe's settings are pinned in its run, as docs/ablations/recipe.yml and
# raw_no_mask.yml have them (cloning of 20k decisions, 12 epochs, no PPO, validated once
# after the last epoch), then each final model on 200 validation episodes per sound split:
# the val scenes, heard = the training sounds, unheard = the val sounds; never a test episode.
# Run (resumable; each (run, seed) about 12-13 min on one core, see docs/learning.md):
#   sb3-davnav bench learning --config docs/ablations/validation.yml --log-root runs/validation
# The summaries go to docs/ablations/validation-runs/ and the report, with the intervals and
# which choice wins, to docs/ablations/validation.md (--report-only rewrites it from them).
scenes: replica_like
profile: small
recipe: cpu
split: val
seeds: [0, 1]
final_episodes: 200     # per sound split: an SR near 80 % carries about +/-5.5 points (Wilson)
eval_episodes: 10
baselines: []           # the choice is between the two recipes; the baselines add nothing here

runs:
  recipe:
    model: davnav
    task: dynamic
    label: DAV-Nav (small), cpu recipe until 2026-12-17 (log mid/side audio, mask input)
    timesteps: 0
    cloning: {decisions: 20000, epochs: 12, eval_every: 0}
    policy_kwargs:             # pinned: the cpu recipe is raw_no_mask's since this choice
      features_extractor_kwargs: {audio_normalization: log, mask_features: true}
  raw_no_mask:
    model: davnav
    task: dynamic
    label: DAV-Nav (small), raw spectrogram, no mask input
    timesteps: 0
    cloning: {decisions: 20000, epochs: 12, eval_every: 0}
    policy_kwargs:
      features_extractor_kwargs: {audio_normalization: none, mask_features: false}
