# Training-log suboptimal (like 25M, "the entire PPO training log"): episodes from every scored checkpoint of
# the run, equal shares, so the data spans the whole PPO run. Lower num_transitions for a 1M sample.
name: training_log
category: 25M
levels: {name: train, start: 0, stop: 200}
num_transitions: 25_000_000
episodes_per_level: null
sources:
  - {checkpoint: all, fraction: 1.0}
