# @package _global_
# Paper §"... using Mixed Expert-Suboptimal Data": half expert, half a ~50%-return checkpoint (1M transitions).
defaults:
  - override /dataset: procgen_mixed_1m
