# @package algo
# CQL on the mini-study's 10,000-transition datasets (conf/experiment/mini_all.yaml): the target network is
# copied every 10 updates instead of 1000, so it is copied as often per epoch as in the paper's 1M-transition
# runs (1M / 256 = 3,906 updates per epoch, 3.9 copies; here 40 updates per epoch, 4 copies). Everything else as
# conf/algo/cql.yaml.
module:
  target_update_freq: 10
