# @package _global_
# Paper §"The Effect of Data Diversity on Generalization": L training levels at a fixed 1M expert transitions
# (L in 200, 400, 800, 1000, 10000, 100000). With n = L + 50, the paper validates on [n-50, n) = [L, L+50)
# and tests on [n, inf) = [L+50, inf); L=200 is the main protocol. Collect the data first with the
# level-diversity recipe: python collect.py recipe=diversity recipe.num_train_levels=L (docs/datasets.md).
#   python train.py -m experiment=level_diversity num_train_levels=200,400,800,1000,10000,100000 env.game=miner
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
