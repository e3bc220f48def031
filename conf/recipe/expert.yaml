# 1M expert (release category 1M_E): the final PPO checkpoint on the 200 training levels.
name: expert
category: 1M_E
levels: {name: train, start: 0, stop: 200}
num_transitions: 1_000_000
episodes_per_level: null
sources:
  - {checkpoint: final, fraction: 1.0}
