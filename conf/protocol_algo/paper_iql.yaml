# @package _global_
# protocol=paper, IQL (official offline/agents/iql.py): 0..255 frames; the actor's argmax (the final
# config's eval_eps 0.0 selects the mode).
algo:
  module:
    scale_pixels: false
    action_selection: greedy
