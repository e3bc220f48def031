# The second mini-study's expert data from many levels (conf/experiment/mini2_expert.yaml): the first
# mini-study's collection (the same category, so the same files), under its own name, so that no
# conf/algo_dataset/*_procgen_mini_* file applies: every target network follows the official rule in updates.
defaults:
  - procgen_mini_levels200
  - _self_
name: procgen_mini2_levels200
