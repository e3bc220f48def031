# @package _global_
# protocol=paper, BC (official offline/agents/bc.py): 0..255 frames; actions sampled from pi (the final
# config's eval_eps 0.001 != 0 selects sampling).
algo:
  module:
    scale_pixels: false
    action_selection: sample
