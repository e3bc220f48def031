defaults:
  - _procgen
  - _self_
name: procgen_expert_1m
category: 1M_E

