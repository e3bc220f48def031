# Fixed episodes per level (paper App. "More scaling analysis"): k episodes on every one of n levels, so the
# dataset grows with n (10 episodes on 200, 400, 800 or 1000 levels in the paper).
name: episodes_per_level
num_levels: 200
category: E_${.episodes_per_level}eps_levels${.num_levels}
levels: {name: train, start: 0, stop: "${..num_levels}"}
num_transitions: null
episodes_per_level: 10
sources:
  - {checkpoint: final, fraction: 1.0}
