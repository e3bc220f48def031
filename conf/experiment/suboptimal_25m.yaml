# @package _global_
# Paper §"The Effect of Data Size on Generalization", suboptimal: 1M transitions sampled uniformly from the
# 25M-step PPO training log (dataset.selection does it), every algorithm x 16 games x 3 seeds, early stopping.
# The 5M and 10M points are experiment=suboptimal_25m_scaling (fixed 3 epochs).
#   python train.py -m experiment=suboptimal_25m hydra/launcher=slurm
defaults:
  - override /dataset: procgen_suboptimal_25m
report:
  experiment: suboptimal_25m
  curve: data_size_suboptimal
  x: ${dataset.selection.num_transitions}  # the data-size axis of the scaling figure
hydra:
  sweeper:
    params:
      algo: bc,bct,dt,bcq,cql,iql
      env.game: bigfish,bossfight,caveflyer,chaser,climber,coinrun,dodgeball,fruitbot,heist,jumper,leaper,maze,miner,ninja,plunder,starpilot
      seed: 0,1,2
