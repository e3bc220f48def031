# @package algo
# As on procgen_mini_levels200 (the same size): the target copied after every update.
defaults:
  - iql_procgen_mini_levels200
