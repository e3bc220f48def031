# @package algo
# IQL on the mini-study's single-level dataset: Polyak averaging, as the paper's single-level runs
# (iql_procgen_level40_mixed.yaml), with tau 0.0489 = 1 - (1 - 0.005)^10, so the target moves as far per epoch
# as with tau 0.005 over the paper's 10x more updates per epoch (100k transitions there, 10,000 here).
module:
  target_update: polyak
  tau: 0.0489
