# Single level 1, mixed (level_1_S): 100k transitions on level 1, half from the final checkpoint,
# half from the one closest to 50% of its score (paper §4.3).
name: level_1_mixed
category: level_1_S
levels: {name: level_1, start: 1, stop: 2}
num_transitions: 100_000
episodes_per_level: null
sources:
  - {checkpoint: final, fraction: 0.5}
  - {checkpoint: "closest:0.5", fraction: 0.5}
