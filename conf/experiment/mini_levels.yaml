# @package _global_
# Part of the mini-study (conf/experiment/mini_all.yaml, the same settings): F2 (more training levels at a fixed size raise test return and shrink the gap).
#   python train.py -m experiment=mini_levels hydra/launcher=local
defaults:
  - mini_all
  - _self_
hydra:
  sweep:
    dir: multirun/mini_levels
  sweeper:
    params:
      mini_condition: levels200,levels10
