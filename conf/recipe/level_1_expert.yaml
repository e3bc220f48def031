# Single level 1, expert (level_1_E): 100k transitions of the final checkpoint on level 1 only.
name: level_1_expert
category: level_1_E
levels: {name: level_1, start: 1, stop: 2}
num_transitions: 100_000
episodes_per_level: null
sources:
  - {checkpoint: final, fraction: 1.0}
