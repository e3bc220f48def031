# @package _global_
# protocol=paper, DT (official offline/agents/dt.py, OfflineDTDataset): frames / 255; actions always sampled
# at temperature 1; a capped selection keeps its last episode whole.
algo:
  module:
    scale_pixels: true
    action_selection: sample
dataset:
  selection:
    whole_episodes: true
