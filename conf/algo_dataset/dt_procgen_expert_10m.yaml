# @package _global_
# DT on procgen_expert_10m: the paper's context length for this dataset (Table "hyperparameters used in Procgen
# experiments"); everything else as conf/algo/dt.yaml.
algo:
  module:
    context_len: 5
