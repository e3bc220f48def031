# @package _global_
# Part of the mini-study (conf/experiment/mini_all.yaml: the same settings, runs and folders):
# F3 (on one level, mixed data: CQL and IQL match or beat BC).
#   python train.py -m experiment=mini_single_level hydra/launcher=local
defaults:
  - mini_all
  - _self_
hydra:
  sweeper:
    params:
      mini_condition: level40_mixed
