# @package _global_
# Paper §"The Effect of Data Diversity on Generalization" (and its appendix figure): L training levels at a
# fixed 1M expert transitions, L in 200, 400, 800, 1000, 10000, 100000. The paper validates on [L, L+50) and
# tests on [L+50, inf) (its n = L + 50: test from 250, 450, ... 100050). Collect the data first with the
# level-diversity recipe: python collect.py recipe=diversity recipe.num_train_levels=L (docs/datasets.md).
# Every algorithm x 16 games x 3 seeds x 6 level counts.
#   python train.py -m experiment=level_diversity hydra/launcher=slurm
#   python train.py -m experiment=level_diversity num_train_levels=800 env.game=miner algo=bc
num_train_levels: 1000
defaults:
  - override /dataset: procgen_expert_1m
dataset:
  name: procgen_levels_${num_train_levels}
  category: 1M_E_levels${num_train_levels}  # where `collect.py recipe=diversity` writes
env:
  splits:
    train: {name: train, start: 0, stop: "${num_train_levels}"}
    val: {name: val, start: "${num_train_levels}", stop: "${add:${num_train_levels},50}"}
    test: {name: test, start: "${add:${num_train_levels},50}", stop: null, any_level: false}
report:
  experiment: level_diversity
  curve: levels_fixed_transitions
  x: ${num_train_levels}
hydra:
  sweeper:
    params:
      num_train_levels: 200,400,800,1000,10000,100000
      algo: bc,bct,dt,bcq,cql,iql
      env.game: bigfish,bossfight,caveflyer,chaser,climber,coinrun,dodgeball,fruitbot,heist,jumper,leaper,maze,miner,ninja,plunder,starpilot
      seed: 0,1,2
