# @package _global_
# CQL on the 1,000 reader demonstrations of experiment=webshop_cpu: the paper's WebShop table's IL-data row
# (alpha 4.0, target every 100 updates). Its human-data row (alpha 7.0, every 1,000) would never copy the
# target network in a 600-update run (docs/results/webshop_cpu/README.md).
algo:
  webshop_module:
    alpha: 4.0
    target_update_freq: 100
