# @package _global_
# The second mini-study's many-level condition (conf/experiment/mini2_expert.yaml): expert data from training
# levels [0, 200), validation on [200, 250), test on [250, 2^31). F1, F4, and F2's many-level point.
defaults:
  - override /dataset: procgen_mini2_levels200
report:
  curve: levels_fixed_transitions
  x: 200
