defaults:
  - _procgen
  - _self_
name: procgen_expert_10m
category: 10M

