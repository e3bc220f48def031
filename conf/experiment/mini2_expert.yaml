# @package _global_
# The second mini-study, part 1 of 3 (docs/results/mini2/README.md): every algorithm on 10,000 expert
# transitions from levels [0, 200), 3 seeds = 18 runs. F1, F4, and F2's many-level point.
#   python train.py -m experiment=mini2_expert hydra/launcher=local   # again = resume
#   python train.py -m experiment=mini2_expert algo=cql seed=1 hydra/launcher=local   # one cell, in its study folder
defaults:
  - _mini2
  - _self_
hydra:
  sweeper:
    params:  # seed-major: a partly run study has every algorithm's first seeds first
      seed: 0,1,2
      algo: bc,cql,bcq,iql,dt,bct
