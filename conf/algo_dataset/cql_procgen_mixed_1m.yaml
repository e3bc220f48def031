# @package algo
# CQL on procgen_mixed_1m: the paper's table uses Polyak averaging here (tau 0.99); the rest as conf/algo/cql.yaml.
module:
  target_update: polyak
  tau: 0.99
