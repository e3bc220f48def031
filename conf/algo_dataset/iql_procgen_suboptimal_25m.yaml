# @package algo
# IQL on procgen_suboptimal_25m: the paper's table (its own sweep on 1M uniformly sampled transitions).
module:
  target_update_freq: 1000
