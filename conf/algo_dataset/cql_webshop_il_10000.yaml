# @package _global_
# CQL on WebShop IL trajectories: the paper's WebShop table (alpha 4.0, target update every 100).
algo:
  webshop_module:
    alpha: 4.0
    target_update_freq: 100
