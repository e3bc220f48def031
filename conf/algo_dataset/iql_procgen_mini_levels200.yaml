# @package algo
# IQL in the FIRST mini-study (conf/experiment/mini_all.yaml, docs/results/mini/), kept as it ran: the target
# Q networks are copied after every update instead of every 100 (the official rule for IQL, final and
# single-level configs alike), meant as "as often per epoch as in the paper's 1M-transition runs" (1M / 512 =
# 1,953 updates per epoch, 19.5 copies; here 20 updates per epoch, 20 copies). Copied after every update, the
# target is the online network one update behind: in effect no target network, and the study's IQL diverged.
# Do not reuse it: every other shipped IQL setting keeps a target network (tests/test_target_rules.py), and a
# run whose losses grow by orders of magnitude says so (results.json "loss_growth").
module:
  target_update_freq: 1
