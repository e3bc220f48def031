# @package _global_
# Part of the mini-study (conf/experiment/mini_all.yaml: the same settings, runs and folders):
# F1 (BC and the sequence models generalize better than BCQ, CQL, IQL) and F4 (train above test).
#   python train.py -m experiment=mini_expert hydra/launcher=local
defaults:
  - mini_all
  - _self_
hydra:
  sweeper:
    params:
      mini_condition: levels200
