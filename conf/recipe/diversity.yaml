# Level diversity (paper §4.4): 1M expert transitions from n training levels, n in {200, 400, 800, 1000,
# 10000, 100000}, collected by a PPO policy trained on those n levels:
#   python -m gendgrl.online.ppo env.game=G env.splits.train.stop=800 env.splits.test.start=800  (test: unseen levels)
#   python collect.py recipe=diversity recipe.num_train_levels=800 env.game=G ppo_run=outputs/ppo/G/levels0-800/seed0
# Offline, train on [0, n), validate on [n, n+50) and test on [n+50, inf) (the paper's test starts 250 ... 100050);
# the collector prints the env.splits overrides for that.
name: diversity
num_train_levels: 200
category: 1M_E_levels${.num_train_levels}
levels: {name: train, start: 0, stop: "${..num_train_levels}"}
num_transitions: 1_000_000
episodes_per_level: null
sources:
  - {checkpoint: final, fraction: 1.0}
