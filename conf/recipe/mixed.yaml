# 1M mixed expert-suboptimal (1M_S): half from the final checkpoint, half from the checkpoint whose
# training-level score is closest to 50% of the final's (paper App. "Dataset Details": ~75% of expert return).
name: mixed
category: 1M_S
levels: {name: train, start: 0, stop: 200}
num_transitions: 1_000_000
episodes_per_level: null
sources:
  - {checkpoint: final, fraction: 0.5}
  - {checkpoint: "closest:0.5", fraction: 0.5}
