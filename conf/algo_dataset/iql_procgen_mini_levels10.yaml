# @package algo
# As on procgen_mini_levels200 (the same size, the first mini-study): the target copied after every update,
# in effect no target network; its IQL diverged (see iql_procgen_mini_levels200.yaml). Kept as it ran.
defaults:
  - iql_procgen_mini_levels200
