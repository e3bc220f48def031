# @package _global_
# The mini-study's few-level condition: as levels200 (the same number of transitions, the same validation
# and test levels) with training levels [0, 10) only. F2's few-level point.
defaults:
  - override /dataset: procgen_mini_levels10
env:
  splits:
    train: {name: train, start: 0, stop: 10}
report:
  curve: levels_fixed_transitions
  x: 10
