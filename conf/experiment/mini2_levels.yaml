# @package _global_
# The second mini-study, part 2 of 3 (docs/results/mini2/README.md): F2. BC and CQL on 10,000 expert
# transitions from levels [0, 10), and on 40,000 from the same 10 levels; 3 seeds = 12 runs. Their
# many-level point (levels [0, 200)) is part 1's.
#   python train.py -m experiment=mini2_levels hydra/launcher=local
#   python train.py -m experiment=mini2_levels mini_condition=mini2_levels10_40k algo=bc seed=0 hydra/launcher=local   # one cell
defaults:
  - _mini2
  - override /mini_condition: mini2_levels10
  - _self_
hydra:
  sweeper:
    params:
      seed: 0,1,2
      mini_condition: mini2_levels10,mini2_levels10_40k
      algo: bc,cql
