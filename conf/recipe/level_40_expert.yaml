# Single level 40, expert (level_40_E): 100k transitions of the final checkpoint on level 40 only.
name: level_40_expert
category: level_40_E
levels: {name: level_40, start: 40, stop: 41}
num_transitions: 100_000
episodes_per_level: null
sources:
  - {checkpoint: final, fraction: 1.0}
