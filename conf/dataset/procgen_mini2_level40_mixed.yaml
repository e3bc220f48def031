# The second mini-study's single-level mixed data (F3): the first mini-study's 10,000 transitions on level 40,
# half expert, half suboptimal (the same files), under its own name (official target-network rules).
defaults:
  - procgen_mini_level40_mixed
  - _self_
name: procgen_mini2_level40_mixed
