# @package _global_
# Paper §"The Effect of Data Size on Generalization", suboptimal: 5M and 10M transitions sampled uniformly from
# the 25M log, trained for a fixed 3 epochs (no early stopping: the paper's rule for 5M and 10M). With
# experiment=suboptimal_25m (the 1M point) it gives the suboptimal data-size figure.
#   python train.py -m experiment=suboptimal_25m_scaling hydra/launcher=slurm
defaults:
  - override /dataset: procgen_suboptimal_25m
trainer:
  max_epochs: 3
callbacks:
  early_stopping: null
report:
  experiment: suboptimal_25m_scaling
  curve: data_size_suboptimal
  x: ${dataset.selection.num_transitions}
hydra:
  sweeper:
    params:
      dataset.selection.num_transitions: 5000000,10000000
      algo: bc,bct,dt,bcq,cql,iql
      env.game: bigfish,bossfight,caveflyer,chaser,climber,coinrun,dodgeball,fruitbot,heist,jumper,leaper,maze,miner,ninja,plunder,starpilot
      seed: 0,1,2
