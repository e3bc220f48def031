# The second mini-study's expert data from few levels: the first mini-study's 10,000 transitions from
# training levels [0, 10) (the same files), under its own name (official target-network rules).
defaults:
  - procgen_mini_levels10
  - _self_
name: procgen_mini2_levels10
