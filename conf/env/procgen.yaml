name: procgen
game: miner
distribution_mode: easy
num_actions: 15
# Contexts are level ranges [start, stop); stop null = 2**31-1. The official code tested with procgen's
# num_levels=0 ("any level", which includes train/val levels): set splits.test.any_level=true for that.
splits:
  train: {name: train, start: 0, stop: 200}
  val: {name: val, start: 200, stop: 250}
  test: {name: test, start: 250, stop: null, any_level: false}
normalization: cobbe2020_easy  # or gen_dgrl (the official plot.py constants; differ for jumper/leaper)
# cap on episode length in rollouts (null = procgen's own limit); tests use small values
max_episode_steps: null
# true: test levels may also be training or validation levels (the single-level experiments test on their
# one training level); otherwise an overlap is refused (gendgrl.config_schema.check_level_splits)
test_levels_may_overlap: false
# true: validation levels may also be training levels (the single-level experiments select their checkpoint
# on their one training level); otherwise an overlap is refused
val_levels_may_overlap: false
