# @package _global_
# protocol=default: this project's protocol. Its values live in the groups they belong to (env, algo,
# callbacks, final_eval): best validation checkpoint, test levels disjoint from train and validation,
# frames / 255, 50 validation episodes on fixed levels, ... docs/protocol.md lists every choice next to the
# paper's and the official code's; protocol=paper switches all of them to the official ones.
protocol:
  name: default
  dir_suffix: ""  # appended to the run folder's algo level (protocol=paper runs never overwrite these)
