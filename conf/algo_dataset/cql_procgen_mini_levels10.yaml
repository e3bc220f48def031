# @package algo
# As on procgen_mini_levels200 (the same size): the target copied every 10 updates.
defaults:
  - cql_procgen_mini_levels200
