# @package _global_
# Paper §"Training and Testing on a Single Environment" (and its appendix figures): train and test on level
# 1 only, 100k expert transitions, every algorithm x 16 games x 3 seeds. The algorithms keep their 1M
# settings (IQL uses Polyak averaging here: conf/algo_dataset/iql_procgen_level1_expert.yaml).
#   python train.py -m experiment=single_level_1_expert hydra/launcher=slurm
#   python train.py -m experiment=single_level_1_expert algo=cql env.game=miner seed=0
defaults:
  - override /dataset: procgen_level1_expert
env:
  splits:
    train: {name: train, start: 1, stop: 2}
    val: {name: val, start: 1, stop: 2}
    test: {name: test, start: 1, stop: 2, any_level: false}
  test_levels_may_overlap: true  # the paper tests on the training level itself
  val_levels_may_overlap: true  # and selects its checkpoint on it
dataset:
  selection:
    levels: [1]
    num_transitions: 100000
report:
  experiment: single_level_1_expert
hydra:
  sweeper:
    params:
      algo: bc,bct,dt,bcq,cql,iql
      env.game: bigfish,bossfight,caveflyer,chaser,climber,coinrun,dodgeball,fruitbot,heist,jumper,leaper,maze,miner,ninja,plunder,starpilot
      seed: 0,1,2
