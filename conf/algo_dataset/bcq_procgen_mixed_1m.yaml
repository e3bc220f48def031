# @package algo
# BCQ on procgen_mixed_1m: the paper's table uses Polyak averaging here (tau 0.5); the rest as conf/algo/bcq.yaml.
module:
  target_update: polyak
  tau: 0.5
