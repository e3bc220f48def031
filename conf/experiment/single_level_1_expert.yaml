# @package _global_
# Train and test on the single level 1 (paper §"Training and Testing on a Single Environment"), 100k transitions.
#   python train.py experiment=single_level_1_expert algo=cql env.game=miner
defaults:
  - override /dataset: procgen_level1_expert
env:
  splits:
    train: {name: train, start: 1, stop: 2}
    val: {name: val, start: 1, stop: 2}
    test: {name: test, start: 1, stop: 2, any_level: false}
dataset:
  selection:
    levels: [1]
    num_transitions: 100000
