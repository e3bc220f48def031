# @package _global_
# Part of the mini-study (conf/experiment/mini_all.yaml: the same settings, runs and folders):
# F2 (more training levels at a fixed size raise test return and shrink the gap).
#   python train.py -m experiment=mini_levels hydra/launcher=local
defaults:
  - mini_all
  - _self_
hydra:
  sweeper:
    params:
      mini_condition: levels200,levels10
