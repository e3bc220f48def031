defaults:
  - _procgen
  - _self_
name: procgen_level1_expert
category: level_1_E

