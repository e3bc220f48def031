# @package _global_
# Paper App. "Scaling number of validation levels": as experiment=level_diversity, but validation levels in
# proportion to the training levels: train [0, L), validate on [L, L + 0.1 L), test on [1.1 L, inf).
# The sweep moves (L, 0.1 L) together, one dict per point (the basic sweeper has no zip).
#   python train.py -m experiment=level_diversity_val_scaled hydra/launcher=slurm
levels: {train: 1000, val: 100}
defaults:
  - override /dataset: procgen_expert_1m
dataset:
  name: procgen_levels_${levels.train}
  category: 1M_E_levels${levels.train}  # the level-diversity datasets: python collect.py recipe=diversity
env:
  splits:
    train: {name: train, start: 0, stop: "${levels.train}"}
    val: {name: val, start: "${levels.train}", stop: "${add:${levels.train},${levels.val}}"}
    test: {name: test, start: "${add:${levels.train},${levels.val}}", stop: null, any_level: false}
report:
  experiment: level_diversity_val_scaled
  curve: levels_proportional_validation
  x: ${levels.train}
hydra:
  sweeper:
    params:
      levels: "{train:200,val:20},{train:400,val:40},{train:800,val:80},{train:1000,val:100},{train:10000,val:1000},{train:100000,val:10000}"
      algo: bc,bct,dt,bcq,cql,iql
      env.game: bigfish,bossfight,caveflyer,chaser,climber,coinrun,dodgeball,fruitbot,heist,jumper,leaper,maze,miner,ninja,plunder,starpilot
      seed: 0,1,2
