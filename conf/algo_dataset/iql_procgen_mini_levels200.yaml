# @package algo
# IQL on the mini-study's 10,000-transition datasets (conf/experiment/mini_all.yaml): the target Q networks
# are copied after every update instead of every 100, as often per epoch as in the paper's 1M-transition runs
# (1M / 512 = 1,953 updates per epoch, 19.5 copies; here 20 updates per epoch, 20 copies). Copied after every
# update, the target is the online network one update behind: in effect no target network, a qualitative
# change the study's page states. Everything else as conf/algo/iql.yaml.
module:
  target_update_freq: 1
