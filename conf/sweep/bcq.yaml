# @package _global_
# The paper's BCQ grid (Appendix "Hyperparameters", Procgen), 3 seeds: python train.py -m sweep=bcq env.game=miner
# (selects algo=bcq itself)
# lr x batch as for BC; the target rule is either a hard copy every {1, 100, 1000} updates or Polyak averaging
# with tau {0.005, 0.5, 0.99} (6 rules, each one dict merged into algo.module); threshold {0.3, 0.5, 0.7}.
# That is 4 x 4 x 6 x 3 = 288 settings x 3 seeds per game.
# (The official repo's grid file used lr 5e-4 x batch {256,512} x threshold {0.01,0.1,0.2,0.4,0.6,0.7,0.8,0.9},
# a hard copy every 100 updates only.)
defaults:
  - override /algo: bcq

hydra:
  sweeper:
    params:
      algo.module.lr: 5e-3,1e-4,5e-4,6e-5
      algo.batch_size: 64,128,256,512
      algo.module: "{target_update:hard,target_update_freq:1},{target_update:hard,target_update_freq:100},{target_update:hard,target_update_freq:1000},{target_update:polyak,tau:0.005},{target_update:polyak,tau:0.5},{target_update:polyak,tau:0.99}"
      algo.module.threshold: 0.3,0.5,0.7
      seed: 0,1,2
