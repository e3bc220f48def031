defaults:
  - _procgen
  - _self_
name: procgen_mixed_1m
category: 1M_S

