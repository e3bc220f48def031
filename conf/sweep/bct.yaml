# @package _global_
# The paper's BCT grid (Appendix "Hyperparameters", Procgen), 3 seeds: python train.py -m sweep=bct env.game=miner
# (the official repo's grid file used lr {5e-4,1e-4,5e-3} x batch {256,512} x context {5,10,30})
defaults:
  - override /algo: bct

hydra:
  sweeper:
    params:
      algo.module.lr: 5e-3,1e-4,5e-4,6e-5
      algo.batch_size: 64,128,256,512
      algo.module.context_len: 5,10,30,50
      seed: 0,1,2
