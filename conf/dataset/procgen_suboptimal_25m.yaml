defaults:
  - _procgen
  - _self_
name: procgen_suboptimal_25m
category: 25M
selection:
  num_transitions: 1000000  # the paper trained on 1M transitions sampled uniformly from the 25M log
  how: random
