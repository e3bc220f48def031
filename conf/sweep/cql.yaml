# @package _global_
# The paper's CQL grid (Appendix "Hyperparameters", Procgen), 3 seeds: python train.py -m sweep=cql env.game=miner
# (selects algo=cql itself)
# lr x batch as for BC; the target rule is either a hard copy every {1, 100, 1000} updates or Polyak averaging
# with tau {0.005, 0.5, 0.99} (6 rules, each one dict merged into algo.module); alpha {0.5, 1, 4, 8}.
# That is 4 x 4 x 6 x 4 = 384 settings x 3 seeds per game.
# (The official repo's grid file used lr {1e-4,5e-4,5e-3} x batch {256,512} x alpha {0.5,1,4} x hard copy every
# {1,100,1000} updates; its tau {0.99,0.5,0.005} had no effect because Polyak averaging was never switched on.)
defaults:
  - override /algo: cql

hydra:
  sweeper:
    params:
      algo.module.lr: 5e-3,1e-4,5e-4,6e-5
      algo.batch_size: 64,128,256,512
      algo.module: "{target_update:hard,target_update_freq:1},{target_update:hard,target_update_freq:100},{target_update:hard,target_update_freq:1000},{target_update:polyak,tau:0.005},{target_update:polyak,tau:0.5},{target_update:polyak,tau:0.99}"
      algo.module.alpha: 0.5,1.0,4.0,8.0
      seed: 0,1,2
