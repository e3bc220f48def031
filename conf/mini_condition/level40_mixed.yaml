# @package _global_
# The mini-study's single-level condition (F3): mixed expert/suboptimal data on level 40, the paper's
# main-text level, with training, validation and test on level 40 only (as the paper's single-level runs).
defaults:
  - override /dataset: procgen_mini_level40_mixed
env:
  splits:
    train: {name: train, start: 40, stop: 41}
    val: {name: val, start: 40, stop: 41}
    test: {name: test, start: 40, stop: 41, any_level: false}
  test_levels_may_overlap: true  # the paper tests on the training level itself
  val_levels_may_overlap: true  # and selects its checkpoint on it
report:
  curve: null
  x: null
