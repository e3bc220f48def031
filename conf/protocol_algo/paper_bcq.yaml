# @package _global_
# protocol=paper, BCQ (official offline/agents/bcq.py): 0..255 frames; epsilon-greedy evaluation with
# eval_eps 0.001.
algo:
  module:
    scale_pixels: false
    action_selection: epsilon_greedy
    epsilon: 0.001
