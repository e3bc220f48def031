# 10M expert (10M): the final checkpoint, 10M transitions on the 200 training levels.
name: expert_10m
category: 10M
levels: {name: train, start: 0, stop: 200}
num_transitions: 10_000_000
episodes_per_level: null
sources:
  - {checkpoint: final, fraction: 1.0}
