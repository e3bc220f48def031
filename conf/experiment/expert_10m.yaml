# @package _global_
# Paper §"The Effect of Data Size on Generalization": 10M expert transitions, trained for a fixed 3 epochs
# (no early stopping); use dataset.selection.num_transitions=5000000 for the 5M point.
defaults:
  - override /dataset: procgen_expert_10m
trainer:
  max_epochs: 3
callbacks:
  early_stopping: null
