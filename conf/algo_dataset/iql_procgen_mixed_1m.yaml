# @package algo
# IQL on procgen_mixed_1m: the paper's table (batch 256, Polyak averaging with tau 0.005).
batch_size: 256
module:
  target_update: polyak
  tau: 0.005
