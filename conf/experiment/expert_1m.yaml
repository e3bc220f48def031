# @package _global_
# Paper §"Generalization to New Environments using Expert Data": 1M expert transitions from levels [0, 200).
#   python train.py -m experiment=expert_1m algo=bc,bcq,cql,iql,bct,dt env.game=bigfish,miner seed=0,1,2
defaults:
  - override /dataset: procgen_expert_1m
