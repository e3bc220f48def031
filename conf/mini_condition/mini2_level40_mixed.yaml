# @package _global_
# The second mini-study's single-level condition (F3): mixed expert/suboptimal data on level 40, with
# training, validation and test on level 40 only (as the paper's single-level runs). The data covers one
# level, so `eval_action_selection: auto` makes every method sample from the softmax of its scores
# (docs/protocol.md row 23): no evaluation replays one trajectory.
defaults:
  - override /dataset: procgen_mini2_level40_mixed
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
