# The mini-study's single-level mixed data: 10,000 transitions on level 40 only, half from the shipped PPO
# policy and half from its shipped suboptimal checkpoint (about 50% of its score, as the paper's second
# checkpoint: assets/README.md), collected on first use (collect.py recipe=level_40_mixed).
defaults:
  - procgen_mini_levels200
  - _self_
name: procgen_mini_level40_mixed
category: mini_mixed_level40_n10000
collect:
  recipe: level_40_mixed
  sources:
    - {checkpoint: final, fraction: 0.5}
    - {checkpoint: "${shipped_policy:${env.game},suboptimal}", fraction: 0.5}
  overrides: [recipe.num_transitions=10000, num_envs=16]
selection:
  levels: [40]
