# The mini-study's expert data from few levels: the same 10,000 transitions (as procgen_mini_levels200) from
# training levels [0, 10) only, so the two differ in level diversity and not in size.
defaults:
  - procgen_mini_levels200
  - _self_
name: procgen_mini_levels10
category: mini_expert_levels10_n10000
collect:
  overrides: [recipe.levels.stop=10, recipe.num_transitions=10000, num_envs=16]
