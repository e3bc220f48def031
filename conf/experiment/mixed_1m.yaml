# @package _global_
# Paper §"... using Mixed Expert-Suboptimal Data" (Figure "1M mixed", Tables 1m_synthetic and
# 1m_synthetic_test): half expert, half a ~50%-return checkpoint (1M transitions), every algorithm x 16 games
# x 3 seeds, early stopping. The per-dataset hyperparameters come from conf/algo_dataset/*_procgen_mixed_1m.yaml.
#   python train.py -m experiment=mixed_1m hydra/launcher=slurm
defaults:
  - override /dataset: procgen_mixed_1m
report:
  experiment: mixed_1m
hydra:
  sweeper:
    params:
      algo: bc,bct,dt,bcq,cql,iql
      env.game: bigfish,bossfight,caveflyer,chaser,climber,coinrun,dodgeball,fruitbot,heist,jumper,leaper,maze,miner,ninja,plunder,starpilot
      seed: 0,1,2
