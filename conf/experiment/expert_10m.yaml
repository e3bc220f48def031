# @package _global_
# Paper §"The Effect of Data Size on Generalization", expert: 5M and 10M transitions of the 10M expert dataset
# (200 training levels), trained for a fixed 3 epochs (no early stopping), every algorithm x 16 games x 5 seeds.
# The 1M point is experiment=expert_1m; the report puts all three on one data-size curve.
#   python train.py -m experiment=expert_10m hydra/launcher=slurm
#   python train.py -m experiment=expert_10m dataset.selection.num_transitions=10000000   # the 10M point only
defaults:
  - override /dataset: procgen_expert_10m
trainer:
  max_epochs: 3
callbacks:
  early_stopping: null
report:
  experiment: expert_10m
  curve: data_size_expert
  x: ${dataset.selection.num_transitions}
hydra:
  sweeper:
    params:
      dataset.selection.num_transitions: 5000000,10000000
      algo: bc,bct,dt,bcq,cql,iql
      env.game: bigfish,bossfight,caveflyer,chaser,climber,coinrun,dodgeball,fruitbot,heist,jumper,leaper,maze,miner,ninja,plunder,starpilot
      seed: 0,1,2,3,4
