# @package _global_
# BCQ on WebShop IL trajectories: the paper's WebShop table (threshold 0.9, target update every 1000).
algo:
  webshop_module:
    threshold: 0.9
    target_update_freq: 1000
