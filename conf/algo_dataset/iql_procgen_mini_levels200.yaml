# @package algo
# IQL on the mini-study's 10,000-transition datasets (conf/experiment/mini_all.yaml): the target Q networks are
# copied after every update instead of every 100, as often per epoch as in the paper's 1M-transition runs
# (1M / 512 = 1,953 updates per epoch, 19.5 copies; here 19.5 updates per epoch). Everything else as
# conf/algo/iql.yaml.
module:
  target_update_freq: 1
