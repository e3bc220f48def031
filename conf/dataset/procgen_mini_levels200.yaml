# The mini-study's expert data from many levels (conf/experiment/mini_all.yaml): sampled-action transitions
# of the shipped PPO policy on training levels [0, 200), collected on first use (collect.py recipe=expert):
# at least 10,000 (the running episodes are finished), of which each run trains on 10,000 (whole episodes
# drawn under its seed, the last one cut). The paper's 1M-expert dataset at 1% of its size.
defaults:
  - _procgen
  - _self_
name: procgen_mini_levels200
category: mini_expert_levels200_n10000
collect:
  recipe: expert
  game: ${env.game}
  checkpoint: ${shipped_policy:${env.game}}
  seed: 0
  overrides: [recipe.levels.stop=200, recipe.num_transitions=10000, num_envs=16]
selection:
  num_transitions: 10000
