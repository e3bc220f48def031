# @package _global_
# The paper's hyperparameter sweep for BC (Appendix "Hyperparameters"; the grid is conf/sweep/bc.yaml) on
# 1M expert data, 16 games x 3 seeds per setting. The paper picks the setting with the best min-max normalized
# train + validation mean, averaged over games: gendgrl-report DIR --select (prints the winning overrides).
#   python train.py -m experiment=hparams_bc hydra/launcher=slurm
#   python train.py -m experiment=hparams_bc dataset=procgen_mixed_1m      # the sweep on another dataset
defaults:
  - override /sweep: bc
  - override /dataset: procgen_expert_1m
report:
  experiment: hparams_bc
hydra:
  sweeper:
    params:
      env.game: bigfish,bossfight,caveflyer,chaser,climber,coinrun,dodgeball,fruitbot,heist,jumper,leaper,maze,miner,ninja,plunder,starpilot
