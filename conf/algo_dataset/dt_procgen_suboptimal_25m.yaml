# @package _global_
# DT on procgen_suboptimal_25m: the paper's context length for this dataset (Table "hyperparameters used in Procgen
# experiments"); everything else as conf/algo/dt.yaml.
algo:
  module:
    context_len: 5
