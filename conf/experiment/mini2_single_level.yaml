# @package _global_
# The second mini-study, part 3 of 3 (docs/results/mini2/README.md): F3. BC, CQL and IQL on 10,000 mixed
# expert/suboptimal transitions on level 40, every method sampling from its scores; 3 seeds = 9 runs.
#   python train.py -m experiment=mini2_single_level hydra/launcher=local
#   python train.py -m experiment=mini2_single_level algo=iql seed=2 hydra/launcher=local   # one cell
defaults:
  - _mini2
  - override /mini_condition: mini2_level40_mixed
  - _self_
hydra:
  sweeper:
    params:
      seed: 0,1,2
      algo: bc,cql,iql
