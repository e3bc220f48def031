# @package _global_
# Train and test on the single level 40 (paper §"Training and Testing on a Single Environment"), 100k transitions.
#   python train.py experiment=single_level_40_mixed algo=cql env.game=miner
defaults:
  - override /dataset: procgen_level40_mixed
env:
  splits:
    train: {name: train, start: 40, stop: 41}
    val: {name: val, start: 40, stop: 41}
    test: {name: test, start: 40, stop: 41, any_level: false}
dataset:
  selection:
    levels: [40]
    num_transitions: 100000
