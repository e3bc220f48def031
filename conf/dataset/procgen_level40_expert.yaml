defaults:
  - _procgen
  - _self_
name: procgen_level40_expert
category: level_40_E

