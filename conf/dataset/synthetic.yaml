# Random episodes written on first use: a dataset that exists everywhere (tests, smoke runs).
defaults:
  - _procgen
  - _self_
name: synthetic
category: synthetic
raw_dir: ${paths.data_dir}/procgen/synthetic/${env.game}
store_dir: ${paths.data_dir}/stores/procgen/synthetic/${env.game}
synthetic:
  num_episodes: 20
  levels: {start: 0, stop: 200}
  min_len: 20
  max_len: 60
  seed: 0
fetch_hint: "it is generated automatically on first use"
