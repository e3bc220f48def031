# @package _global_
# Paper §"Generalization to New Environments using Expert Data" (Figure "1M expert", Tables 1m_expert and
# 1m_expert_test): 1M expert transitions from levels [0, 200), every algorithm x 16 games x 5 seeds, early
# stopping on validation return (patience 10).
#   python train.py -m experiment=expert_1m hydra/launcher=slurm            # the paper's grid (480 runs)
#   python train.py -m experiment=expert_1m env.game=miner seed=0           # narrowed: 6 runs
#   gendgrl-report multirun/train/<date> --compare paper
defaults:
  - override /dataset: procgen_expert_1m
report:
  experiment: expert_1m
  curve: data_size_expert  # the 1M point of the data-size figure (x: the dataset's transitions)
hydra:
  sweeper:
    params:
      algo: bc,bct,dt,bcq,cql,iql
      env.game: bigfish,bossfight,caveflyer,chaser,climber,coinrun,dodgeball,fruitbot,heist,jumper,leaper,maze,miner,ninja,plunder,starpilot
      seed: 0,1,2,3,4
