# F2's second half (conf/experiment/mini2_levels.yaml): 4x the data on the same 10 levels. 40,000 expert
# transitions of the shipped PPO policy from training levels [0, 10), against 10,000 from [0, 200): more data
# on the same levels against more levels at the same size. Collected on first use.
defaults:
  - procgen_mini_levels10
  - _self_
name: procgen_mini2_levels10_40k
category: mini_expert_levels10_n40000
collect:
  overrides: [recipe.levels.stop=10, recipe.num_transitions=40000, num_envs=16]
selection:
  num_transitions: 40000
