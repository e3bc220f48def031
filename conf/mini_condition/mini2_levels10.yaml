# @package _global_
# The second mini-study's few-level condition (F2): as mini2_levels200 (the same size, validation and test
# levels) with training levels [0, 10) only.
defaults:
  - override /dataset: procgen_mini2_levels10
env:
  splits:
    train: {name: train, start: 0, stop: 10}
report:
  curve: levels_fixed_transitions
  x: 10
