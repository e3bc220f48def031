# @package _global_
# The paper's BC grid (Appendix "Hyperparameters", Procgen), 3 seeds: python train.py -m sweep=bc env.game=miner
# (the official repo's grid file used lr {1e-4,5e-4,5e-3} x batch {256,512})
defaults:
  - override /algo: bc

hydra:
  sweeper:
    params:
      algo.module.lr: 5e-3,1e-4,5e-4,6e-5
      algo.batch_size: 64,128,256,512
      seed: 0,1,2
