# @package _global_
# Paper App. "More scaling analysis": a fixed 10 expert episodes on each of n training levels, n in 200, 400,
# 800, 1000 (so the data grows with n); validate on [n, n+50), test on [n+50, inf), as for level diversity.
# Collect first: python collect.py recipe=episodes_per_level recipe.num_levels=n (docs/datasets.md).
#   python train.py -m experiment=episodes_per_level hydra/launcher=slurm
num_levels: 200
episodes_per_level: 10
defaults:
  - override /dataset: procgen_expert_1m
dataset:
  name: procgen_${episodes_per_level}eps_levels${num_levels}
  category: E_${episodes_per_level}eps_levels${num_levels}  # where the episodes_per_level recipe writes
env:
  splits:
    train: {name: train, start: 0, stop: "${num_levels}"}
    val: {name: val, start: "${num_levels}", stop: "${add:${num_levels},50}"}
    test: {name: test, start: "${add:${num_levels},50}", stop: null, any_level: false}
report:
  experiment: episodes_per_level
  curve: levels_fixed_episodes
  x: ${num_levels}
hydra:
  sweeper:
    params:
      num_levels: 200,400,800,1000
      algo: bc,bct,dt,bcq,cql,iql
      env.game: bigfish,bossfight,caveflyer,chaser,climber,coinrun,dodgeball,fruitbot,heist,jumper,leaper,maze,miner,ninja,plunder,starpilot
      seed: 0,1,2
