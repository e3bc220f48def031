# @package _global_
# Paper: 1M transitions sampled uniformly from the 25M-step PPO training log (dataset.selection does it).
defaults:
  - override /dataset: procgen_suboptimal_25m
