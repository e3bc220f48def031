# Single level 40, mixed (level_40_S): 100k transitions on level 40, half from the final checkpoint,
# half from the one closest to 50% of its score (paper §4.3).
name: level_40_mixed
category: level_40_S
levels: {name: level_40, start: 40, stop: 41}
num_transitions: 100_000
episodes_per_level: null
sources:
  - {checkpoint: final, fraction: 0.5}
  - {checkpoint: "closest:0.5", fraction: 0.5}
