# @package algo
# IQL in the second mini-study's single-level condition: the project's single-level IQL rule, Polyak
# averaging with tau 0.005 (the paper: single-level runs use the 1M-expert settings "except for IQL, which uses
# Polyak averaging"), as on the paper-scale level-40 data.
defaults:
  - iql_procgen_level40_mixed
  - _self_
