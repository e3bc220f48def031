# The learning-budget study's data (conf/experiment/budget.yaml): sampled-action transitions of the shipped
# PPO policy on levels [1000, 1200), which no other experiment trains, validates or tests on (the findings
# studies use [0, 200), [200, 250) and [250, ...) with their test draws), collected on first use: at least
# 10,000 (the running episodes are finished), of which each run trains on 10,000.
defaults:
  - _procgen
  - _self_
name: procgen_budget
category: budget_expert_levels1000-1200_n10000
collect:
  recipe: expert
  game: ${env.game}
  checkpoint: ${shipped_policy:${env.game}}
  seed: 0
  overrides: [recipe.levels.start=1000, recipe.levels.stop=1200, recipe.num_transitions=10000, num_envs=16]
selection:
  num_transitions: 10000
