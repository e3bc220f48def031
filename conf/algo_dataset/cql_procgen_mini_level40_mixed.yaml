# @package algo
# CQL on the mini-study's single-level dataset (10,000 transitions): the target network is copied every 100
# updates instead of 1000, as often per epoch as in the paper's 100k-transition single-level runs (390 updates
# per epoch there, 40 here).
module:
  target_update_freq: 100
