# @package _global_
# F2's second half: the few-level condition with 4x the data (40,000 transitions from [0, 10)), the same
# validation and test levels.
defaults:
  - override /dataset: procgen_mini2_levels10_40k
env:
  splits:
    train: {name: train, start: 0, stop: 10}
report:
  curve: null
  x: null
