# @package algo
# IQL on a single-level dataset: the paper uses the 1M-expert settings for single-level runs, "except for IQL,
# which uses Polyak averaging". It gives no tau; 0.005 is the one IQL tau in its table (and the official default).
# (The official configs/offline/single/iql.json kept the hard copy.)
module:
  target_update: polyak
  tau: 0.005
